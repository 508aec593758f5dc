"""Learning curve: train a config on a train split, score train and held-out val every N steps.

    .venv/bin/python benchmarks/learning_curve.py --config CFG --data DIR --out OUT
        [--steps S] [--stop S] [--every N] [--set KEY=VALUE ...] [--const-frames K] [--threads T]
        [--init-from CKPT]
    .venv/bin/python benchmarks/learning_curve.py --protocol configs/experiments/cpu.toml --preset crossroad
        --out OUT [--data DIR] [...]
    .venv/bin/python benchmarks/learning_curve.py --protocol configs/experiments/cpu.toml
        --data experiments/cpu/data --out OUT [...]

With `--protocol`, the run config is the protocol file's [data], [model] and [train] tables, and the
preset's data (`[experiment.presets.NAME]`: scene file, train / val segments, frames; train seed 0,
val seed 1) is generated once into `--data` (default `OUT/data`) with `simdata generate --workers W
--resume` (`[experiment] workers`, default 1; `simdata.invoke.generate`). The protocol file is read
by `hgeo.experiment.protocol.load_protocol`, the reader of `hgeo experiment`. With `--protocol` and
`--data` but no `--preset`, the curve trains and scores on the protocol's own prepared splits
(`hgeo experiment prepare`: the train mixture and its held-out val).

Training is `hgeo.train.loop.train_with` run in chunks (`Harness.stop_after`, then `resume`: the
schedule follows `train.steps`, the data order and RNG continue exactly), and each point of the curve is
`hgeo.train.evaluate.evaluate` of `OUT/run/last.pt` on the `train` and `val` splits (the OpenLane-V2
centerline metrics: DET_l, TOP_ll, DET_t, OLS). The training losses come from `OUT/run/metrics.jsonl`.
`--init-from CKPT` starts the run from another run's weights (`hgeo train --init-from`: matching names
and shapes; a fresh optimiser and schedule, so a finished run continued this way is a warm restart).
The curve's step 0 is then the loaded weights.

Beside the curve, the constant predictor (`hgeo.experiment.references.constant_predictor`): one
training frame's centerlines and lane-lane topology, copied with confidence 1 into every held-out
frame (no traffic elements). It is scored for `--const-frames` training frames spread over the
split; the best and the median are reported. A model whose val DET_l does not clearly beat the best
constant guess has learnt a fixed layout, not to see lanes. When the run reads a prior, the
nearest-prior predictor (`hgeo.experiment.references.nearest_prior_predictor`: the lanes of the
training frame whose prior overlaps most, over shifts of up to 3 m) is scored beside it.

`--set model.num_queries=48` (repeatable) overrides a key of the run config as `hgeo train --set`
does; values are TOML (`true`, `3e-3`, `"global"`, `[1]`).

Writes, atomically and after every point (a killed run loses nothing):
    OUT/learning_curve.json   config, overrides, constant predictor, points, s/step
    OUT/learning_curve.png    DET_l and TOP_ll (train, val, constant) and the losses against steps
"""

from __future__ import annotations

import argparse
import statistics
import sys
from pathlib import Path

LOSS_KEYS = ('loss', 'lane_cls', 'lane_pts', 'topo_ll', 'topo_lt', 'te_cls', 'te_giou', 'gcl', 'bev_seg')


def generate(protocol, preset: str, data: Path) -> None:
    """The preset's train (seed 0) and val (seed 1) splits under `data` (kept when already made)."""
    from hgeo.experiment.protocol import scene_path
    from simdata.invoke import generate as simdata_generate

    p = protocol.presets[preset]
    for split, segments, seed in (('train', p.train_segments, 0), ('val', p.val_segments, 1)):
        simdata_generate(scene_path(p.scene), data, split=split, segments=segments, frames=p.frames, seed=seed,
                         workers=protocol.workers)


class Split:
    """Some of a split's frames, loaded once and kept in memory, scored by `hgeo.train.evaluate.evaluate`.

    Args:
        limit: keep at most this many frames, evenly spread over the split (0: all).
        cache: keep each loaded frame in memory (`train.cache_in_memory`; small CPU sets).
    """

    def __init__(self, data_root, split: str, data_cfg, limit: int = 0, cache: bool = True):
        import numpy as np

        from hgeo.data import OpenLaneDataset
        from hgeo.train.memory_cache import MemoryCache

        ds = OpenLaneDataset(data_root, split, data_cfg)
        idx = list(range(len(ds)))
        if limit and limit < len(idx):
            idx = sorted(set(np.linspace(0, len(ds) - 1, limit).round().astype(int).tolist()))
        self.name, self.data_root, self.frames = split, data_root, idx
        self.all = MemoryCache(ds) if cache else ds

    def score(self, ckpt) -> dict:
        """`hgeo eval`'s centerline metrics of checkpoint `ckpt` on these frames (and its step)."""
        from hgeo.train.evaluate import evaluate

        return evaluate(ckpt, self.data_root, split=self.name, frames=self.frames, dataset=self.all, batch_size=4,
                        progress=False)


def plot(path: Path, report: dict) -> None:
    """The curve as a PNG, written atomically."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    from simdata.files import atomic_write_figure

    pts = report['points']
    steps = [p['step'] for p in pts]
    const = report.get('constant') or {}
    fig, axes = plt.subplots(1, 3, figsize=(13, 3.8), dpi=100)
    for ax, metric in zip(axes[:2], ('DET_l', 'TOP_ll')):
        for split, style in (('train', 'o-'), ('val', 's-')):
            ax.plot(steps, [p[split][metric] for p in pts], style, ms=3, label=split)
        if const:
            ax.axhline(const['best'][metric], color='k', ls='--', lw=1, label='constant (best frame)')
        if report.get('nearest_prior'):
            ax.axhline(report['nearest_prior']['metrics'][metric], color='k', ls=':', lw=1, label='nearest prior')
        ax.set_xlabel('step')
        ax.set_title(metric)
        ax.set_ylim(bottom=0)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    losses = report.get('losses', [])
    ax = axes[2]
    for key in LOSS_KEYS:
        vals = [(r['step'], r[key]) for r in losses if key in r]
        if vals:
            ax.plot(*zip(*vals), lw=1, label=key)
    ax.set_yscale('log')
    ax.set_xlabel('step')
    ax.set_title('training losses')
    ax.grid(alpha=0.3)
    if ax.get_legend_handles_labels()[0]:  # no losses logged yet at step 0
        ax.legend(fontsize=7)
    fig.suptitle(report.get('title', ''), fontsize=9)
    fig.tight_layout()
    atomic_write_figure(path, fig)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    ap.add_argument('--config', type=Path, help='an hgeo run config (or --protocol)')
    ap.add_argument('--protocol', type=Path, help='an experiment protocol (configs/experiments/*.toml)')
    ap.add_argument('--preset', help='with --protocol: the preset whose data to use (generated when missing)')
    ap.add_argument('--data', type=Path, help='a dataset with train and val splits (--protocol: default OUT/data)')
    ap.add_argument('--out', type=Path, required=True)
    ap.add_argument('--steps', type=int, help='override train.steps (the schedule length)')
    ap.add_argument('--stop', type=int, help='stop the curve at this step (the schedule still follows --steps)')
    ap.add_argument('--every', type=int, help='steps between points of the curve (default: protocol or 100)')
    ap.add_argument('--set', dest='overrides', action='append', default=[], metavar='KEY=VALUE')
    ap.add_argument('--const-frames', type=int)
    ap.add_argument('--threads', type=int, default=0, help='torch threads (0: torch default)')
    ap.add_argument('--title', default='')
    ap.add_argument('--init-from', type=Path, help="start from this checkpoint's weights (a fresh schedule)")
    ap.add_argument('--no-references', action='store_true',
                    help='skip the constant and nearest-prior predictors (e.g. a warm restart on the data of a '
                         'curve that has them)')
    ap.add_argument('--train-eval-frames', type=int, default=40,
                    help='training frames scored at each point, evenly spread (0: all)')
    args = ap.parse_args(argv)

    import torch

    from hgeo.config import ConfigError
    from hgeo.experiment.protocol import load_protocol
    from hgeo.experiment.references import constant_predictor, nearest_prior_predictor
    from hgeo.train.config import Config
    from hgeo.train.errors import TrainingError
    from hgeo.train.evaluate import EvaluationError
    from hgeo.train.loop import Harness, train_with
    from hgeo.train.run_log import training_rows
    from simdata.invoke import GenerateCommandError
    from simdata.tomlconfig import parse_assignments

    if args.threads:
        torch.set_num_threads(args.threads)
    try:
        sets = parse_assignments(args.overrides)
        sets['train.eval_interval'] = 0
        if args.steps is not None:
            sets.update({'train.steps': args.steps, 'train.epochs': 0})
        if args.protocol:
            proto = load_protocol(args.protocol)
            if args.preset is None and args.data is None:
                raise ValueError(f'{args.protocol}: expected --preset (one of {", ".join(proto.presets)}) or '
                                 '--data (the prepared data of `hgeo experiment prepare`)')
            if args.preset is not None and args.preset not in proto.presets:
                raise ValueError(f'{args.protocol}: --preset: expected one of {", ".join(proto.presets)}, '
                                 f'got {args.preset!r}')
            cfg, every, const_frames = proto.config(sets, '--set'), proto.every, proto.const_frames
            args.data = args.data or args.out / 'data'
            args.config = args.protocol
        elif args.config and args.data:
            cfg, every, const_frames = Config.load(args.config, sets), 100, 8
        else:
            raise ValueError('expected --config CFG --data DIR, or --protocol FILE --preset NAME')
    except (ConfigError, ValueError) as e:
        print(f'learning_curve: {e}', file=sys.stderr)
        return 2
    args.every = args.every or every
    args.const_frames = args.const_frames or const_frames
    if args.protocol and args.preset is not None:
        try:
            generate(proto, args.preset, args.data)
        except GenerateCommandError as e:
            print(f'learning_curve: {e}', file=sys.stderr)
            return 1
    run = args.out / 'run'
    end = min(cfg.train.steps, args.stop or cfg.train.steps)
    report = {'title': args.title or f'{args.config.name} {" ".join(args.overrides)}', 'config': str(args.config),
              'overrides': args.overrides, 'data': str(args.data), 'steps': cfg.train.steps, 'every': args.every,
              'init_from': str(args.init_from) if args.init_from else None,
              'threads': torch.get_num_threads(), 'points': [], 'losses': []}
    try:
        if not args.no_references:
            report['constant'] = constant_predictor(args.data, args.const_frames)
            c = report['constant']['best']
            print(f'constant predictor (best of {report["constant"]["frames"]} frames): val DET_l {c["DET_l"]:.4f} '
                  f'TOP_ll {c["TOP_ll"]:.4f} OLS {c["OLS"]:.4f}; median DET_l {report["constant"]["median_DET_l"]:.4f}',
                  flush=True)
        if cfg.data.prior.source != 'none' and not args.no_references:
            near = nearest_prior_predictor(args.data, cfg.data)
            report['nearest_prior'] = {k: near[k] for k in ('metrics', 'frames', 'mean_iou', 'mean_shift_m')}
            m = near['metrics']
            print(f'nearest-prior predictor: val DET_l {m["DET_l"]:.4f} TOP_ll {m["TOP_ll"]:.4f} OLS {m["OLS"]:.4f}',
                  flush=True)
        cache = cfg.train.cache_in_memory
        splits = {'train': Split(args.data, 'train', cfg.data, args.train_eval_frames, cache),
                  'val': Split(args.data, 'val', cfg.data, 0, cache)}
        report['eval_frames'] = {k: len(v.frames) for k, v in splits.items()}
        train_seconds, step = 0.0, 0
        resume = (run / 'last.pt').exists()
        while True:
            if step > 0 or not resume:
                init = None if resume or args.init_from is None else str(args.init_from)
                res = train_with(Harness(stop_after=step, dataset=splits['train'].all), cfg, args.data, run,
                                 resume=resume, progress=False, init_from=init)
                train_seconds += res['seconds']
                resume = True
            point = {'step': step, 'train_seconds': round(train_seconds, 1)}
            for split in ('train', 'val'):
                m = splits[split].score(run / 'last.pt')
                point[split] = {k: m[k] for k in ('DET_l', 'TOP_ll', 'DET_t', 'TOP_lt', 'OLS')}
                step = m['step']
            report['points'].append(point)
            report['losses'] = training_rows(run)
            trained = [p for p in report['points'] if p['step'] > 0]
            if trained:
                report['seconds_per_step'] = round(train_seconds / trained[-1]['step'], 3)  # frame loading included
                logged = [r['seconds'] for r in report['losses'] if 'seconds' in r]
                if logged:  # the optimiser step alone, once the frames are in memory
                    report['median_step_seconds'] = round(statistics.median(logged), 3)
            from simdata.files import atomic_write_json
            atomic_write_json(args.out / 'learning_curve.json', report, indent=1, allow_nan=True)
            plot(args.out / 'learning_curve.png', report)
            print(f'step {step:5d}  train DET_l {point["train"]["DET_l"]:.4f} TOP_ll {point["train"]["TOP_ll"]:.4f}  '
                  f'val DET_l {point["val"]["DET_l"]:.4f} TOP_ll {point["val"]["TOP_ll"]:.4f} '
                  f'OLS {point["val"]["OLS"]:.4f}  ({train_seconds:.0f} s training)', flush=True)
            if step >= end:
                break
            step = min(end, step + args.every)
    except (TrainingError, EvaluationError) as e:
        print(f'learning_curve: {e}', file=sys.stderr)
        return 1
    return 0


if __name__ == '__main__':
    raise SystemExit(main())

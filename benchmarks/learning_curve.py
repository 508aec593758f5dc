"""Learning curve: train a config on a train split, score train and held-out val every N steps.

    .venv/bin/python benchmarks/learning_curve.py --config CFG --data DIR --out OUT
        [--steps S] [--stop S] [--every N] [--set KEY=VALUE ...] [--const-frames K] [--threads T]
    .venv/bin/python benchmarks/learning_curve.py --protocol configs/experiments/cpu.toml --preset crossroad
        --out OUT [--data DIR] [...]

With `--protocol`, the run config is the protocol file's [data], [model] and [train] tables, and the
preset's data (`[experiment.presets.NAME]`: scene file, train / val segments, frames; train seed 0,
val seed 1) is generated once into `--data` (default `OUT/data`) with `simdata generate --workers W`
(`[experiment] workers`, default 1).

Training is `hgeo.train.loop.train_with` run in chunks (`Harness.stop_after`, then `resume`: the
schedule follows `train.steps`, the data order and RNG continue exactly), and each point of the curve is
`hgeo.train.evaluate.evaluate` of `OUT/run/last.pt` on the `train` and `val` splits (the OpenLane-V2
centerline metrics: DET_l, TOP_ll, DET_t, OLS). The training losses come from `OUT/run/metrics.jsonl`.

Beside the curve, the constant predictor (`hgeo.experiment.references.constant_predictor`): one
training frame's centerlines and lane-lane topology, copied with confidence 1 into every held-out
frame (no traffic elements). It is scored for `--const-frames` training frames spread over the
split; the best and the median are reported. A model whose val DET_l does not clearly beat the best
constant guess has learnt a fixed layout, not to see lanes.

`--set model.num_queries=48` (repeatable) overrides any key of the flat config (`Config.flat()`);
values are parsed as TOML (`true`, `3e-3`, `"global"`, `[1]`).

Writes, atomically and after every point (a killed run loses nothing):
    OUT/learning_curve.json   config, overrides, constant predictor, points, s/step
    OUT/learning_curve.png    DET_l and TOP_ll (train, val, constant) and the losses against steps
"""

from __future__ import annotations

import argparse
import io
import json
import statistics
import sys
import tomllib
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
LOSS_KEYS = ('loss', 'lane_cls', 'lane_pts', 'topo_ll', 'topo_lt', 'te_cls', 'te_giou', 'gcl', 'bev_seg')


@dataclass(frozen=True)
class Preset:
    """One `[experiment.presets.NAME]` table.

    Attributes:
        scene: scene TOML (relative to the repository root) or preset name.
        train_segments: segments of the train split (seed 0).
        val_segments: segments of the held-out val split (seed 1).
        frames: frames per segment.
    """

    scene: str
    train_segments: int
    val_segments: int
    frames: int


@dataclass(frozen=True)
class Protocol:
    """An experiment protocol file (`configs/experiments/*.toml`).

    Attributes:
        name: the protocol's name.
        every: steps between points of the learning curve.
        const_frames: training frames tried as the constant predictor.
        workers: `simdata generate --workers` when the protocol's data is generated.
        presets: `{name: Preset}`.
        run: the `hgeo.config.Config` of its [data], [model] and [train] tables.
    """

    name: str
    every: int
    const_frames: int
    workers: int
    presets: dict
    run: object


def load_protocol(path) -> Protocol:
    """Read a protocol file; a ValueError naming the file and key on a bad or missing value."""
    from hgeo.config import Config

    path = Path(path)
    try:
        table = tomllib.loads(path.read_text())
    except (OSError, tomllib.TOMLDecodeError) as e:
        raise ValueError(f'{path}: cannot read: {e}') from None
    exp = table.pop('experiment', None)
    if not isinstance(exp, dict):
        raise ValueError(f'{path}: experiment: expected a table')  # noqa: TRY004 - a config error
    presets = {}
    for name, p in (exp.get('presets') or {}).items():
        try:
            presets[name] = Preset(**p)
        except TypeError as e:
            raise ValueError(f'{path}: experiment.presets.{name}: {e}') from None
        for key in ('train_segments', 'val_segments', 'frames'):
            v = getattr(presets[name], key)
            if not isinstance(v, int) or v < 1:
                raise ValueError(f'{path}: experiment.presets.{name}.{key}: expected an integer >= 1, got {v!r}')
    if not presets:
        raise ValueError(f'{path}: experiment.presets: expected at least one preset table')
    every, const, workers = exp.get('every', 100), exp.get('const_frames', 8), exp.get('workers', 1)
    for key, v in (('every', every), ('const_frames', const), ('workers', workers)):
        if not isinstance(v, int) or v < 1:
            raise ValueError(f'{path}: experiment.{key}: expected an integer >= 1, got {v!r}')
    return Protocol(str(exp.get('name', path.stem)), every, const, workers, presets, Config.from_dict(table, str(path)))


def generate(preset: Preset, data: Path, workers: int = 1) -> None:
    """The preset's train (seed 0) and val (seed 1) splits under `data`, unless already there."""
    import subprocess

    exe = str(Path(sys.executable).parent / 'simdata')
    scene = str(ROOT / preset.scene) if (ROOT / preset.scene).exists() else preset.scene
    for split, segments, seed in (('train', preset.train_segments, 0), ('val', preset.val_segments, 1)):
        if list(data.glob(f'data_dict_*_{split}.pkl')):
            continue
        subprocess.run([exe, 'generate', scene, '--out', str(data), '--segments', str(segments), '--frames',
                        str(preset.frames), '--seed', str(seed), '--split', split, '--workers', str(workers), '--quiet'],
                       check=True)


def parse_override(text: str) -> tuple[str, object]:
    """`KEY=VALUE` with VALUE read as TOML; a ValueError naming the text otherwise."""
    key, sep, raw = text.partition('=')
    if not sep or not key.strip():
        raise ValueError(f'--set {text!r}: expected KEY=VALUE')
    try:
        value = tomllib.loads(f'v = {raw.strip()}')['v']
    except tomllib.TOMLDecodeError:
        value = raw.strip()  # a bare word: a string
    if isinstance(value, list):
        value = tuple(value)
    return key.strip(), value


def with_overrides(cfg, overrides: list[str], steps: int | None):
    """`cfg` with the `--set` overrides applied through its flat form, in-training eval off."""
    from hgeo.config import Config

    flat = dict(cfg.flat())
    for text in overrides:
        key, value = parse_override(text)
        if key not in flat:
            raise ValueError(f'--set {text!r}: {cfg.source} has no key {key!r}')
        flat[key] = value
    if steps is not None:
        flat['train.steps'] = steps
        flat['train.epochs'] = 0
    flat['train.eval_interval'] = 0
    return Config.from_flat(flat, source=f'{cfg.source} + --set')


class Split:
    """One split's frames, loaded once and kept in memory, and its GT collection.

    Args:
        limit: keep at most this many frames, evenly spread over the split (0: all).
        cache: keep each loaded frame in memory (`train.cache_in_memory`; small CPU sets).
    """

    def __init__(self, data_root, split: str, data_cfg, limit: int = 0, cache: bool = True):
        import numpy as np

        from hgeo.data import OpenLaneDataset
        from hgeo.train.evaluate import gt_collection
        from hgeo.train.memory_cache import MemoryCache

        ds = OpenLaneDataset(data_root, split, data_cfg)
        idx = list(range(len(ds)))
        if limit and limit < len(idx):
            idx = sorted(set(np.linspace(0, len(ds) - 1, limit).round().astype(int).tolist()))
        self.name = split
        self.all = MemoryCache(ds) if cache else ds
        self.frames = torch_subset(self.all, idx)
        gt = gt_collection(data_root, split)
        keep = {tuple(ds.tokens[i]) for i in idx}
        self.gt = {t: v for t, v in gt.items() if tuple(t) in keep}

    def score(self, ckpt) -> dict:
        """`hgeo eval`'s centerline metrics of checkpoint `ckpt` on these frames (and its step)."""
        import torch

        from hgeo.data import collate
        from hgeo.metrics import evaluate_centerline
        from hgeo.train.checkpoint import load_model
        from hgeo.train.evaluate import predict
        from hgeo.train.submission import submission

        device = 'cuda' if torch.cuda.is_available() else 'cpu'  # as hgeo train and hgeo eval choose
        model, _, state = load_model(ckpt, device)
        loader = torch.utils.data.DataLoader(self.frames, batch_size=4, shuffle=False, collate_fn=collate)
        results = {t: r for t, r in predict(model, loader, device, progress=False).items() if t in self.gt}
        m = evaluate_centerline(self.gt, submission(results), split=self.name)
        return {**{k: float(m[k]) for k in ('DET_l', 'TOP_ll', 'DET_t', 'TOP_lt', 'OLS')},
                'step': int(state['step']), 'frames': len(results)}


def torch_subset(ds, idx):
    import torch
    return torch.utils.data.Subset(ds, idx)


def logged_losses(run: Path) -> list[dict]:
    path = run / 'metrics.jsonl'
    if not path.exists():
        return []
    rows = [json.loads(line) for line in path.read_text().splitlines() if line.strip()]
    return sorted((r for r in rows if 'loss' in r), key=lambda r: r['step'])


def plot(path: Path, report: dict) -> None:
    """The curve as a PNG, written atomically."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    from simdata.files import atomic_write

    pts = report['points']
    steps = [p['step'] for p in pts]
    const = report.get('constant') or {}
    fig, axes = plt.subplots(1, 3, figsize=(13, 3.8), dpi=100)
    for ax, metric in zip(axes[:2], ('DET_l', 'TOP_ll')):
        for split, style in (('train', 'o-'), ('val', 's-')):
            ax.plot(steps, [p[split][metric] for p in pts], style, ms=3, label=split)
        if const:
            ax.axhline(const['best'][metric], color='k', ls='--', lw=1, label='constant (best frame)')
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
    ax.legend(fontsize=7)
    fig.suptitle(report.get('title', ''), fontsize=9)
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format='png')
    plt.close(fig)
    atomic_write(path, buf.getvalue())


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
    ap.add_argument('--train-eval-frames', type=int, default=40,
                    help='training frames scored at each point, evenly spread (0: all)')
    args = ap.parse_args(argv)

    import torch

    from hgeo.config import Config, ConfigError
    from hgeo.experiment.references import constant_predictor
    from hgeo.train.errors import TrainingError
    from hgeo.train.evaluate import EvaluationError
    from hgeo.train.loop import Harness, train_with

    if args.threads:
        torch.set_num_threads(args.threads)
    try:
        if args.protocol:
            proto = load_protocol(args.protocol)
            if args.preset not in proto.presets:
                raise ValueError(f'{args.protocol}: --preset: expected one of {", ".join(proto.presets)}, '
                                 f'got {args.preset!r}')
            base, every, const_frames = proto.run, proto.every, proto.const_frames
            args.data = args.data or args.out / 'data'
            args.config = args.protocol
        elif args.config and args.data:
            base, every, const_frames = Config.load(args.config), 100, 8
        else:
            raise ValueError('expected --config CFG --data DIR, or --protocol FILE --preset NAME')
        cfg = with_overrides(base, args.overrides, args.steps)
    except (ConfigError, ValueError) as e:
        print(f'learning_curve: {e}', file=sys.stderr)
        return 2
    args.every = args.every or every
    args.const_frames = args.const_frames or const_frames
    if args.protocol:
        generate(proto.presets[args.preset], args.data, proto.workers)
    run = args.out / 'run'
    end = min(cfg.train.steps, args.stop or cfg.train.steps)
    report = {'title': args.title or f'{args.config.name} {" ".join(args.overrides)}', 'config': str(args.config),
              'overrides': args.overrides, 'data': str(args.data), 'steps': cfg.train.steps, 'every': args.every,
              'threads': torch.get_num_threads(), 'points': [], 'losses': []}
    try:
        report['constant'] = constant_predictor(args.data, args.const_frames)
        c = report['constant']['best']
        print(f'constant predictor (best of {report["constant"]["frames"]} frames): val DET_l {c["DET_l"]:.4f} '
              f'TOP_ll {c["TOP_ll"]:.4f} OLS {c["OLS"]:.4f}; median DET_l {report["constant"]["median_DET_l"]:.4f}',
              flush=True)
        cache = cfg.train.cache_in_memory
        splits = {'train': Split(args.data, 'train', cfg.data, args.train_eval_frames, cache),
                  'val': Split(args.data, 'val', cfg.data, 0, cache)}
        report['eval_frames'] = {k: len(v.gt) for k, v in splits.items()}
        train_seconds, step = 0.0, 0
        resume = (run / 'last.pt').exists()
        while True:
            if step > 0 or not resume:
                res = train_with(Harness(stop_after=step, dataset=splits['train'].all), cfg, args.data, run,
                                 resume=resume, progress=False)
                train_seconds += res['seconds']
                resume = True
            point = {'step': step, 'train_seconds': round(train_seconds, 1)}
            for split in ('train', 'val'):
                m = splits[split].score(run / 'last.pt')
                point[split] = {k: m[k] for k in ('DET_l', 'TOP_ll', 'DET_t', 'TOP_lt', 'OLS')}
                step = m['step']
            report['points'].append(point)
            report['losses'] = logged_losses(run)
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

"""One (row, seed) run of an experiment table, in its own process: train, then score.

    python -m hgeo.experiment.worker RUN_DIR --data DATA [--threads T]

`RUN_DIR/run.json` (written by `hgeo.experiment.run`) holds the flat config, the seed, whether the
row is untrained and the evaluations to make. The worker trains into `RUN_DIR/train/` (the
`hgeo train` run folder: `last.pt`, `metrics.jsonl`, `config.json`; a partly trained run resumes
exactly), scores each evaluation into `RUN_DIR/eval/<split>-<condition>.json` (kept: a killed run
does not score again what it has scored; val with all views also gets the continuous
`hgeo.diagnostics.SUMMARY_COLUMNS`), and writes `RUN_DIR/metrics.json` last, atomically: a run
is finished when that file exists. Exit status 0 on success, 1 with one line on stderr otherwise.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import time
from pathlib import Path

from hgeo.diagnostics import SUMMARY_COLUMNS
from hgeo.train.run_log import median_step_seconds
from simdata.files import atomic_write, atomic_write_json


def _train(cfg, data: str, train_dir: Path, untrained: bool, init_from: str | None = None) -> int:
    """Train (or resume) into `train_dir`, a new run starting from the weights of `init_from` when
    given; the step of its `last.pt`."""
    from hgeo.train.checkpoint import load_checkpoint
    from hgeo.train.loop import Harness, train_with

    ckpt = train_dir / 'last.pt'
    target = 0 if untrained else cfg.train.steps
    step = int(load_checkpoint(ckpt)['step']) if ckpt.exists() else None
    if step is None or step < target:
        train_with(Harness(stop_after=target), cfg, data, train_dir, resume=step is not None, progress=False,
                   init_from=init_from if step is None else None)
    return int(load_checkpoint(ckpt)['step'])


def curve(train_dir: Path, names) -> list[dict]:
    """The in-training evaluations of `train_dir/metrics.jsonl` (`train.eval_interval`), in step order:
    `[{'step', name: value ...}]` (the last record of a step, after a resume)."""
    path = train_dir / 'metrics.jsonl'
    points: dict = {}
    if path.exists():
        for line in path.read_text().splitlines():
            try:
                rec = json.loads(line)
            except ValueError:
                continue  # a line cut by a kill
            ev = rec.get('eval') if isinstance(rec, dict) else None
            if isinstance(ev, dict) and 'error' not in ev:
                points[int(rec['step'])] = {'step': int(rec['step'])} | {k: ev[k] for k in names if k in ev}
    return [points[k] for k in sorted(points)]


def _params(ckpt: Path) -> int:
    from hgeo.train.checkpoint import load_checkpoint
    return int(sum(v.numel() for v in load_checkpoint(ckpt)['model'].values() if hasattr(v, 'numel')))


def _summary_columns(ckpt: Path, data: str, split: str, submission: Path, subset: str) -> dict:
    """`hgeo.diagnostics.summary_columns` of the run's evaluation: from the submission `hgeo eval`
    wrote beside its metrics, or (when it is gone) from running the checkpoint again."""
    from hgeo.diagnostics import summary_columns

    return summary_columns(ckpt, data, split, submission=submission if submission.exists() else None,
                           subset=subset)


def data_segmenter(cfg, data):
    """`cfg` with a learned prior's relative `data.prior.segmenter` taken inside the prepared `data`
    (where `hgeo experiment prepare` trains it)."""
    import dataclasses

    prior = cfg.data.prior
    if prior.source != 'learned' or Path(prior.segmenter).is_absolute():
        return cfg
    prior = dataclasses.replace(prior, segmenter=str(Path(data).resolve() / prior.segmenter))
    return dataclasses.replace(cfg, data=dataclasses.replace(cfg.data, prior=prior))


def run_one(run_dir: Path, data: str) -> dict:
    """Train and score the run described by `run_dir/run.json`; returns (and writes) its metrics (the
    metrics of its `model.task`, `hgeo.experiment.tasks`)."""
    from hgeo.experiment.tasks import METRICS as TASK_METRICS
    from hgeo.experiment.tasks import evaluate_run, task_of
    from hgeo.train.config import Config

    spec = json.loads((run_dir / 'run.json').read_text())
    task = task_of(spec['config'])
    metric_names = TASK_METRICS[task]
    cfg = data_segmenter(Config.from_flat(spec['config'], str(run_dir / 'run.json')), data)
    train_dir = run_dir / 'train'
    t0 = time.perf_counter()
    step = _train(cfg, data, train_dir, spec['untrained'], spec.get('init_from'))
    train_seconds = time.perf_counter() - t0
    ckpt = train_dir / 'last.pt'
    scores: dict = {}
    eval_ms = []
    for ev in spec['evaluations']:
        out = run_dir / 'eval' / f'{ev["split"]}-{ev["condition"]}.json'
        fresh = not out.exists()
        if fresh:
            t = time.perf_counter()
            m = evaluate_run(task, ckpt, data, split=ev['simdata_split'], drop_cams=tuple(ev['drop']), out=out,
                             progress=False)
            m['ms_per_frame'] = 1000 * (time.perf_counter() - t) / max(1, m['frames'])
        else:
            m = json.loads(out.read_text())
        if (task == 'centerline' and (ev['split'], ev['condition']) == ('val', 'all')
                and not set(SUMMARY_COLUMNS) <= m.keys()):
            m |= _summary_columns(ckpt, data, ev['simdata_split'], out.with_suffix('.pkl'), cfg.data.subset)
            fresh = True
        if fresh:
            atomic_write_json(out, m, indent=2, allow_nan=True)
        scores.setdefault(ev['split'], {})[ev['condition']] = (
            {k: m[k] for k in metric_names} | {k: m[k] for k in SUMMARY_COLUMNS if k in m} | {'frames': m['frames']})
        if ev['condition'] == 'all':
            eval_ms.append(m['ms_per_frame'])
    metrics = {
        'row': spec['row'], 'seed': spec['seed'], 'config_hash': spec['config_hash'], 'step': step,
        'params': _params(ckpt), 'train_s_per_step': median_step_seconds(train_dir),
        'eval_ms_per_frame': statistics.mean(eval_ms) if eval_ms else float('nan'),
        'train_seconds': train_seconds, 'scores': scores,
    }
    if cfg.train.eval_interval:
        metrics['curve'] = curve(train_dir, metric_names)
    atomic_write_json(run_dir / 'metrics.json', metrics, indent=2, allow_nan=True)
    return metrics


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog='python -m hgeo.experiment.worker')
    parser.add_argument('run_dir')
    parser.add_argument('--data', required=True)
    parser.add_argument('--threads', type=int, default=0, help='torch threads (0: torch default)')
    args = parser.parse_args(argv)
    if args.threads > 0:
        import torch
        torch.set_num_threads(args.threads)
        torch.set_num_interop_threads(1)
    run_dir = Path(args.run_dir)
    error = run_dir / 'error.txt'
    error.unlink(missing_ok=True)
    try:
        m = run_one(run_dir, args.data)
    except Exception as e:  # noqa: BLE001 - any failure of one run is reported by the runner, the others go on
        line = f'{type(e).__name__}: {" ".join(str(e).split())}'
        atomic_write(error, (line + '\n').encode())
        print(f'run {run_dir} failed: {line}', file=sys.stderr)
        import traceback
        traceback.print_exc()  # into the run's log.txt; the runner reports error.txt's one line
        return 1
    val = m['scores'].get('val', {}).get('all', {})
    names = [k for k in val if k != 'frames' and k not in SUMMARY_COLUMNS]
    print(f'run {args.run_dir}: step {m["step"]}, ' + ', '.join(f'{k} {val.get(k, float("nan")):.4f}' for k in names))
    return 0


if __name__ == '__main__':
    os.environ.setdefault('PYTHONHASHSEED', '0')
    raise SystemExit(main())

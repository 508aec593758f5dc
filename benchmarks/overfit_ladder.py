"""The overfit ladder: how well the protocol's model fits 1 frame, 16 frames and the whole train
split within a step budget, with the exact road map as input and with the cameras.

    .venv/bin/python benchmarks/overfit_ladder.py --protocol cpu --data DATA --out OUT
        [--rungs 1,16,full] [--inputs prior,cameras] [--steps 1=300,16=1000,full=1500]
        [--set model.decoder="refine" ...] [--jobs 2]

A decoder that cannot take 16 frames near DET_l 1 with the exact map (`model.bev_input = "prior"`,
the `gt` prior) has a bug in its coordinates, its matching or its loss scale; that is what the first
two rungs are for. Rung `1` is one crossroad frame and rung `16` two crossroad networks of 8 frames
(`cpu_crossroad`, generated once under OUT/data, seeds 7 and 8); `full` is the protocol's train
split in DATA (`hgeo experiment prepare`). Every (rung, input) trains the protocol's `[data]`,
`[model]`, `[train]` with `--set` overrides in a fresh process pinned to one torch thread, then
scores the frames it trained on with the OpenLane-V2 metrics and the localisation diagnostic. It prints one row per run
(train DET_l, TOP_ll, recall at 3 m, median matched Frechet distance, s/step, seconds) and writes
OUT/ladder.json; a finished run (OUT/<tag>/result.json) is reused.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SCENE = ROOT / 'configs' / 'experiments' / 'scenes' / 'cpu_crossroad.toml'
#: rung -> (segments, frames, seed) of the generated ladder data
RUNGS = {'1': (1, 1, 7), '16': (2, 8, 8)}
DEFAULT_STEPS = {'1': 300, '16': 1000, 'full': 1500}


def ladder_data(out: Path, rung: str) -> Path:
    """The generated frames of a small rung (made once under `out`)."""
    from simdata.invoke import generate

    segments, frames, seed = RUNGS[rung]
    return generate(SCENE, out / f'rung{rung}', segments=segments, frames=frames, seed=seed)


def rung_config(protocol: str, bev_input: str, steps: int, sets: dict):
    """The protocol's run config with `bev_input`, `steps` and the `--set` overrides."""
    from hgeo.experiment.protocol import load_protocol

    overrides = {'model.bev_input': 'prior' if bev_input == 'prior' else 'cameras', 'train.steps': steps,
                 'train.eval_interval': 0, **sets}
    return load_protocol(protocol).config(overrides, 'the ladder config')


def run_one(protocol: str, data: Path, out: Path, bev_input: str, steps: int, sets: dict) -> dict:
    """Train and score one rung in this process (one torch thread); its result row."""
    import torch

    from hgeo.diagnostics import summary_columns
    from hgeo.train.evaluate import evaluate
    from hgeo.train.loop import train
    from hgeo.train.run_log import median_step_seconds

    torch.set_num_threads(1)
    cfg = rung_config(protocol, bev_input, steps, sets)
    t0 = time.perf_counter()
    train(cfg, data, out, progress=False, resume=(out / 'last.pt').exists())
    seconds = time.perf_counter() - t0
    m = evaluate(out / 'last.pt', data, split='train', progress=False)
    d = summary_columns(out / 'last.pt', data, split='train')
    return {'steps': steps, 'seconds': seconds, 's_per_step': median_step_seconds(out),
            'frames': m['frames'], 'DET_l': m['DET_l'], 'TOP_ll': m['TOP_ll'], 'OLS': m['OLS'], **d}


def _job(args, tag: str, data: Path, bev_input: str, steps: int):
    """The `hgeo.experiment.pool.Job` of one rung and input: this script's worker, one thread, writing OUT/result.json."""
    from hgeo.experiment.pool import Job

    out = args.out / tag
    cmd = [sys.executable, __file__, '--worker', '--protocol', args.protocol, '--data', str(data), '--out', str(out),
           '--inputs', bev_input, '--steps', str(steps)]
    for s in args.set:
        cmd += ['--set', s]
    return Job(tag, cmd, out / 'log.txt', 1, {'PYTHONHASHSEED': '0'})


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    ap.add_argument('--protocol', default='cpu')
    ap.add_argument('--data', type=Path, required=True, help='the protocol DATA folder (for the full rung)')
    ap.add_argument('--out', type=Path, required=True)
    ap.add_argument('--rungs', default='1,16,full')
    ap.add_argument('--inputs', default='prior,cameras')
    ap.add_argument('--steps', default='', help='per-rung budgets, e.g. 1=300,16=1000,full=1500')
    ap.add_argument('--set', action='append', default=[], help='dotted config override key=value (TOML value)')
    ap.add_argument('--jobs', type=int, default=2)
    ap.add_argument('--worker', action='store_true', help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.worker:
        from simdata.files import atomic_write_json
        from simdata.tomlconfig import parse_assignments
        r = run_one(args.protocol, args.data, args.out, args.inputs, int(args.steps), parse_assignments(args.set))
        atomic_write_json(args.out / 'result.json', r, indent=2)
        return 0

    budgets = dict(DEFAULT_STEPS)
    budgets.update({k: int(v) for k, v in (p.split('=') for p in args.steps.split(',') if p)})
    rungs, inputs = args.rungs.split(','), args.inputs.split(',')
    args.out.mkdir(parents=True, exist_ok=True)
    datas = {r: (args.data if r == 'full' else ladder_data(args.out / 'data', r)) for r in rungs}
    jobs = [(f'{r}_{i}', datas[r], i, budgets[r], r) for r in rungs for i in inputs]
    from hgeo.experiment.pool import run_pool

    todo = [j for j in jobs if not (args.out / j[0] / 'result.json').exists()]  # finished rungs are kept
    for f in run_pool([_job(args, *j[:4]) for j in todo], args.jobs):
        if f.returncode != 0:
            raise RuntimeError(f'{f.job.key} failed; see {f.job.log}')
    results = [json.loads((args.out / j[0] / 'result.json').read_text()) for j in jobs]
    print(f'{"rung":>5} {"input":>8} {"steps":>5} {"DET_l":>6} {"TOP_ll":>6} {"R@3m":>5} {"Frechet":>7} '
          f'{"s/step":>6} {"seconds":>7}')
    rows = []
    for (tag, _, bev_input, steps, rung), r in zip(jobs, results):
        rows.append({'rung': rung, 'input': bev_input, **r})
        print(f'{rung:>5} {bev_input:>8} {steps:>5} {r["DET_l"]:>6.3f} {r["TOP_ll"]:>6.3f} {r["recall_3m"]:>5.2f} '
              f'{r["median_matched_frechet_m"]:>7.2f} {r["s_per_step"]:>6.2f} {r["seconds"]:>7.0f}')
    from simdata.files import atomic_write_json
    atomic_write_json(args.out / 'ladder.json', {'protocol': args.protocol, 'set': args.set, 'rows': rows}, indent=2)
    print(f'wrote {args.out / "ladder.json"}')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())

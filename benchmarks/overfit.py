"""The 4-frame overfit of configs/tiny.toml: DET_l over training seeds and torch thread counts.

    .venv/bin/python benchmarks/overfit.py [--seeds 0,1,2,3,4] [--threads 1,2] [--steps N] [--jobs J]
                                           [--data DIR] [--out DIR]

Generates the scene of configs/overfit_scene.toml once (4 rendered frames, seed 3: the data of
tests/hgeo/test_end_to_end.py), then for every (seed, threads) pair trains configs/tiny.toml with
`train.seed = seed` in a fresh process pinned to that many torch threads (`OMP_NUM_THREADS`,
`torch.set_num_threads`) with deterministic algorithms, and scores the training frames
(`hgeo eval --split train`). One row per run (DET_l, TOP_ll, first and last logged total loss and
lane-point loss, seconds),
then the untrained model's DET_l and min / median / max DET_l over the runs; OUT/overfit.json
holds every row. The floor of the test (`DET_L_FLOOR` in tests/hgeo/test_end_to_end.py) must sit
well below the minimum printed here. Ten runs take ~10 trainings of ~2-5 minutes each on a
2-core machine; `--jobs` runs several at once on a larger one (the threads of each run stay pinned).
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
TINY = ROOT / 'configs' / 'tiny.toml'
SCENE = ROOT / 'configs' / 'overfit_scene.toml'
SCENE_SEED = 3


def generate(out: Path) -> Path:
    """The 4 rendered frames of `SCENE` under `out` (kept when already there)."""
    from simdata.invoke import generate as simdata_generate

    return simdata_generate(SCENE, out, split='train', frames=4, segments=1, seed=SCENE_SEED)


def pin(threads: int) -> None:
    """torch threads and deterministic algorithms, as the test pins them."""
    import torch
    torch.set_num_threads(threads)
    torch.use_deterministic_algorithms(True, warn_only=True)


def run_one(data: Path, out: Path, seed: int, threads: int, steps: int | None) -> dict:
    """Train and score one (seed, threads) pair in this process; the result row."""
    import time

    from hgeo.train.config import Config
    from hgeo.train.evaluate import evaluate
    from hgeo.train.loop import train
    from hgeo.train.run_log import logged

    pin(threads)
    cfg = Config.load(TINY).replace_train(seed=seed, **({'steps': steps} if steps else {}))
    t0 = time.perf_counter()
    train(cfg, data, out, progress=False)
    seconds = time.perf_counter() - t0
    m = evaluate(out / 'last.pt', data, split='train', progress=False)
    losses, pts = logged(out), logged(out, 'lane_pts')
    return {'seed': seed, 'threads': threads, 'steps': cfg.train.steps, 'DET_l': m['DET_l'], 'TOP_ll': m['TOP_ll'],
            'OLS': m['OLS'], 'loss_first': losses[0], 'loss_last': losses[-1], 'lane_pts_first': pts[0],
            'lane_pts_last': pts[-1], 'seconds': seconds}


def _job(data: Path, out: Path, seed: int, threads: int, steps: int | None):
    """The `hgeo.experiment.pool.Job` of one (seed, threads) pair: this script's worker, writing OUT/result.json."""
    from hgeo.experiment.pool import Job

    cmd = [sys.executable, __file__, '--worker', '--data', str(data), '--out', str(out), '--seeds', str(seed),
           '--threads', str(threads)] + (['--steps', str(steps)] if steps else [])
    return Job((seed, threads), cmd, out / 'log.txt', threads)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    ap.add_argument('--seeds', default='0,1,2,3,4', help='training seeds (train.seed), comma-separated')
    ap.add_argument('--threads', default='1,2', help='torch thread counts, comma-separated')
    ap.add_argument('--steps', type=int, default=None, help='override train.steps (a reduced check)')
    ap.add_argument('--jobs', type=int, default=1, help='runs at once')
    ap.add_argument('--data', type=Path, default=None, help='dataset folder (generated there when missing)')
    ap.add_argument('--out', type=Path, default=None, help='folder for the runs and overfit.json')
    ap.add_argument('--worker', action='store_true', help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    seeds = [int(s) for s in args.seeds.split(',')]
    threads = [int(t) for t in args.threads.split(',')]
    from simdata.files import atomic_write_json

    if args.worker:
        atomic_write_json(args.out / 'result.json', run_one(args.data, args.out, seeds[0], threads[0], args.steps))
        return 0

    from hgeo.experiment.pool import run_pool

    out = args.out or Path(tempfile.mkdtemp(prefix='overfit_'))
    data = generate(args.data or out / 'data')
    pairs = [(s, t) for s in seeds for t in threads]
    dirs = {(s, t): out / f'seed{s}_threads{t}' for s, t in pairs}
    for f in run_pool([_job(data, dirs[p], *p, args.steps) for p in pairs], args.jobs):
        if f.returncode != 0:
            raise RuntimeError(f'seed {f.job.key[0]}, {f.job.key[1]} threads failed; see {f.job.log}')
    rows = [json.loads((dirs[p] / 'result.json').read_text()) for p in pairs]

    from hgeo.experiment.references import untrained_checkpoint
    from hgeo.train.config import Config
    from hgeo.train.evaluate import evaluate
    pin(threads[0])
    untrained = evaluate(untrained_checkpoint(Config.load(TINY), out / 'untrained.pt'), data, split='train',
                         progress=False)['DET_l']

    print(f'{"seed":>4} {"threads":>7} {"steps":>5} {"DET_l":>7} {"TOP_ll":>7} {"loss":>17} {"lane_pts":>13} '
          f'{"seconds":>8}')
    for r in rows:
        print(f'{r["seed"]:>4} {r["threads"]:>7} {r["steps"]:>5} {r["DET_l"]:>7.3f} {r["TOP_ll"]:>7.3f} '
              f'{r["loss_first"]:>8.2f} -> {r["loss_last"]:<6.2f} {r["lane_pts_first"]:>5.3f} -> '
              f'{r["lane_pts_last"]:<5.3f} {r["seconds"]:>8.0f}')
    det = [r['DET_l'] for r in rows]
    falls = [r['lane_pts_first'] / r['lane_pts_last'] for r in rows]
    print(f'untrained DET_l {untrained:.3f}')
    print(f'DET_l over {len(rows)} runs: min {min(det):.3f}, median {statistics.median(det):.3f}, max {max(det):.3f}')
    print(f'lane_pts first/last logged: min {min(falls):.1f}x, median {statistics.median(falls):.1f}x')
    summary = {'rows': rows, 'untrained_DET_l': untrained, 'DET_l_min': min(det),
               'DET_l_median': statistics.median(det), 'DET_l_max': max(det)}
    atomic_write_json(out / 'overfit.json', summary, indent=2)
    print(f'wrote {out / "overfit.json"}')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())

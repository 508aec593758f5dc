"""What the restricted unpickler and the submission limits cost on a realistic submission.

    OMP_NUM_THREADS=1 .venv/bin/python benchmarks/safe_loading.py [--frames 200] [--lanes 300] [--tes 100]
                                                                  [--runs 3]

Prints the pickle size, `pickle.loads` against `simdata.safe_pickle.loads`, and
`hgeo.metrics.check_submission` (validation with the limits), the median of ``--runs`` runs each.
Then the refusals that must not cost what the hostile input would (tests/hgeo/metrics/test_safe_loading.py
checks that they happen, this how long they take): a small pickle of a million shared lane dicts and
one of a 10^5 x 10^5 topology matrix of shared rows, each loaded and refused by `check_submission`
with the file's value budget, and `hgeo.metrics.limits.exceeds` on 10^10 shared values; each as a
median, and as a ratio to validating the realistic submission above.
"""

from __future__ import annotations

import argparse
import pickle
import statistics
import tempfile
import time
from pathlib import Path

import numpy as np

from hgeo.metrics import SubmissionError, check_submission
from hgeo.metrics.io import load_submission, value_budget
from hgeo.metrics.limits import exceeds
from simdata import safe_pickle


def submission(frames: int, lanes: int, tes: int, seed: int = 0) -> dict:
    """An official-format centerline submission: float32 points and topology, float confidences."""
    rng = np.random.default_rng(seed)
    results = {}
    for f in range(frames):
        results[('val', '00000', str(f))] = {'predictions': {
            'lane_centerline': [{'id': i, 'points': rng.normal(size=(11, 3)).astype(np.float32),
                                 'confidence': float(rng.random())} for i in range(lanes)],
            'traffic_element': [{'id': lanes + i, 'attribute': 1, 'points': rng.random((2, 2)).astype(np.float32),
                                 'confidence': 0.5} for i in range(tes)],
            'topology_lclc': rng.random((lanes, lanes)).astype(np.float32),
            'topology_lcte': rng.random((lanes, tes)).astype(np.float32)}}
    return {'method': 'benchmark', 'results': results}


def median_of(fn, runs: int = 3) -> float:
    times = []
    for _ in range(runs):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return statistics.median(times)


def hostile(kind: str) -> dict:
    """A one-frame submission that a small pickle holds and that would expand enormously: ``lanes``
    (10^6 references to one lane dict) or ``matrix`` (a 10^5 x 10^5 topology of one shared row)."""
    sub = submission(1, 2, 1)
    preds = next(iter(sub['results'].values()))['predictions']
    if kind == 'lanes':
        preds['lane_centerline'] = [preds['lane_centerline'][0]] * 10 ** 6
    else:
        preds['topology_lclc'] = [[0.0] * 10 ** 5] * 10 ** 5
    return sub


def refuse(path: Path, tokens) -> str:
    """Load the pickle at ``path`` and validate it as ``hgeo score`` does; the refusal's message."""
    try:
        check_submission(load_submission(path), tokens, max_values=value_budget(path))
    except SubmissionError as e:
        return str(e)
    raise SystemExit(f'safe_loading: {path} was not refused')


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    ap.add_argument('--frames', type=int, default=200)
    ap.add_argument('--lanes', type=int, default=300)
    ap.add_argument('--tes', type=int, default=100)
    ap.add_argument('--runs', type=int, default=3)
    args = ap.parse_args()
    def timed(fn):
        return median_of(fn, args.runs)

    sub = submission(args.frames, args.lanes, args.tes)
    blob = pickle.dumps(sub)
    tokens = list(sub['results'])
    print(f'{args.frames} frames x {args.lanes} lanes / {args.tes} traffic elements: {len(blob) / 2 ** 20:.1f} MiB')
    print(f'pickle.loads       {timed(lambda: pickle.loads(blob)) * 1e3:7.0f} ms')
    print(f'safe_pickle.loads  {timed(lambda: safe_pickle.loads(blob)) * 1e3:7.0f} ms')
    t = timed(lambda: check_submission(sub, tokens, max_values=len(blob) * 4))
    print(f'check_submission   {t * 1e3:7.0f} ms ({t / args.frames * 1e3:.2f} ms per frame)')
    with tempfile.TemporaryDirectory() as tmp:
        for kind in ('lanes', 'matrix'):
            bad = hostile(kind)
            path = Path(tmp) / f'{kind}.pkl'
            path.write_bytes(pickle.dumps(bad))
            r = timed(lambda path=path, bad=bad: refuse(path, list(bad['results'])))
            print(f'refuse {kind:6s}      {r * 1e3:7.0f} ms for a {path.stat().st_size / 2 ** 20:.1f} MiB pickle '
                  f'(x{r / t:.2f} the realistic check): {refuse(path, list(bad["results"]))[:70]}')
    row = [0.0] * 10 ** 5
    e = timed(lambda: exceeds([row] * 10 ** 5, 10 ** 4))
    print(f'exceeds 10^10      {e * 1e3:7.1f} ms (x{e / t:.4f} the realistic check)')


if __name__ == '__main__':
    main()

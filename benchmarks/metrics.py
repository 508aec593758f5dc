"""Benchmark of the centerline metrics: 100 frames, 50 GT x 300 predicted lanes each.

Run single-threaded:  .venv/bin/python benchmarks/metrics.py [--frames 100] [--devkit-frames 3]
Prints the median ms per frame (each frame scored on its own, and the whole
evaluation divided by the number of frames), the peak traced memory, and two
comparisons:
- against the real devkit (`openlanev2==2.1.0`, its `evaluate()` alone, one frame
  at a time, F-score stubbed out) on the first `--devkit-frames` frames of the
  same scene, when `.venv-devkit/bin/python` exists (`make devkit`; see
  `--devkit-python`): median ms/frame ours vs devkit;
- against a strawman: our own pure-Python transcription of the devkit's distance
  stage (Chamfer mask + DP Fréchet per pair), which is several times slower than
  the real devkit and is only a fallback where the devkit is not installed.
"""

import os

for var in ('OMP_NUM_THREADS', 'OPENBLAS_NUM_THREADS', 'MKL_NUM_THREADS'):
    os.environ[var] = '1'

import argparse
import pickle
import statistics
import tempfile
import time
import tracemalloc

import numpy as np

from hgeo.metrics import evaluate_centerline
from hgeo.metrics.devkit_parity import DevkitJob, run_devkit


def scene(num_frames=100, num_gt=50, num_pred=300, seed=0):
    """Synthetic frames: GT lanes in the BEV range, predictions = noisy GT copies and clutter."""
    rng = np.random.default_rng(seed)
    gt, results = {}, {}
    for f in range(num_frames):
        start = np.stack([rng.uniform(-50, 30, num_gt), rng.uniform(-25, 25, num_gt), np.zeros(num_gt)], 1)
        heading = rng.uniform(-0.4, 0.4, num_gt)
        length = rng.uniform(10, 40, num_gt)
        t = np.linspace(0, 1, 11)[None, :, None]
        direction = np.stack([np.cos(heading), np.sin(heading), np.zeros(num_gt)], 1)
        lanes = (start[:, None] + t * (length[:, None, None] * direction[:, None])).astype(np.float32)
        src = rng.integers(0, num_gt, num_pred)
        preds = lanes[src] + rng.normal(0, 0.7, (num_pred, 11, 3))
        clutter = rng.random(num_pred) < 0.3
        preds[clutter] += rng.uniform(-30, 30, (clutter.sum(), 1, 3)) * [1, 1, 0]
        topo = (rng.random((num_gt, num_gt)) < 0.04).astype(np.int8)
        tes = [{'id': f't{i}', 'category': 1, 'attribute': int(rng.integers(0, 13)),
                'points': np.float32([[100 * i, 100], [100 * i + 60, 160]])} for i in range(8)]
        token = ('val', f'{f // 10:05d}', str(f))
        gt[token] = {'annotation': {
            'lane_centerline': [{'id': str(i), 'points': lanes[i]} for i in range(num_gt)],
            'traffic_element': tes,
            'topology_lclc': topo,
            'topology_lcte': (rng.random((num_gt, 8)) < 0.1).astype(np.int8)}}
        results[token] = {'predictions': {
            'lane_centerline': [{'id': i, 'points': preds[i], 'confidence': float(rng.random())}
                                for i in range(num_pred)],
            'traffic_element': [dict(t, id=1000 + i, confidence=float(rng.random()),
                                     points=t['points'] + rng.normal(0, 5, (2, 2))) for i, t in enumerate(tes)],
            'topology_lclc': rng.random((num_pred, num_pred)),
            'topology_lcte': rng.random((num_pred, 8))}}
    return gt, {'method': 'bench', 'results': results}


def python_frechet(a, b):
    n, m = len(a), len(b)
    ca = [[0.0] * m for _ in range(n)]
    for i in range(n):
        for j in range(m):
            d = sum((float(a[i][k]) - float(b[j][k])) ** 2 for k in range(3)) ** 0.5
            if i == 0 and j == 0:
                ca[i][j] = d
            elif i == 0:
                ca[i][j] = max(ca[0][j - 1], d)
            elif j == 0:
                ca[i][j] = max(ca[i - 1][0], d)
            else:
                ca[i][j] = max(min(ca[i - 1][j], ca[i][j - 1], ca[i - 1][j - 1]), d)
    return ca[n - 1][m - 1]


def python_chamfer(g, p):
    d = [[sum((float(x[k]) - float(y[k])) ** 2 for k in range(3)) ** 0.5 for y in g] for x in p]
    a = sum(min(row) for row in d) / len(p)
    b = sum(min(d[i][j] for i in range(len(p))) for j in range(len(g))) / len(g)
    return (a + b) / 2


def python_frame(frame, preds):
    """The devkit's per-pair distance stage in plain Python (mask by Chamfer, then Fréchet)."""
    gts = [x['points'].tolist() for x in frame['annotation']['lane_centerline']]
    ps = [x['points'].tolist() for x in preds['predictions']['lane_centerline']]
    for g in gts:
        r = max(0.5, 1 - 5e-3 * min(sum(c * c for c in q) ** 0.5 for q in g))
        for p in ps:
            if python_chamfer(g, p) * r < 3.0:
                python_frechet(p, g)


HERE = os.path.dirname(os.path.abspath(__file__))
DEVKIT_PYTHON = os.path.join(os.path.dirname(HERE), '.venv-devkit', 'bin', 'python')
DEVKIT_META = {'method': 'bench', 'e-mail': 'bench@example.com', 'institution / company': 'hgeo',
               'country / region': 'US', 'authors': ['hgeo']}


def devkit_ms_per_frame(python, gt, sub, tokens):
    """The real devkit's evaluate() on each token alone (`hgeo.metrics.devkit_parity.run_devkit`): ms per frame."""
    with tempfile.TemporaryDirectory() as tmp:
        jobs = []
        for i, t in enumerate(tokens):
            gp, pp = os.path.join(tmp, f'gt{i}.pkl'), os.path.join(tmp, f'pred{i}.pkl')
            with open(gp, 'wb') as f:
                pickle.dump({t: gt[t]}, f)
            with open(pp, 'wb') as f:
                pickle.dump(dict(DEVKIT_META, results={t: sub['results'][t]}), f)
            jobs.append(DevkitJob(str(i), 'centerline', gp, pp))
        results = run_devkit(python, jobs, tmp).values()
    errors = [r['error'] for r in results if 'error' in r]
    if errors:
        raise SystemExit(f'devkit failed: {errors[0]}')
    return [1e3 * r['seconds'] / r['frames'] for r in results]


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument('--frames', type=int, default=100)
    parser.add_argument('--reference-frames', type=int, default=3,
                        help='frames timed with the pure-Python strawman (0: skip)')
    parser.add_argument('--devkit-frames', type=int, default=3,
                        help='frames timed with the real devkit when its interpreter exists (0: skip)')
    parser.add_argument('--devkit-python', default=DEVKIT_PYTHON)
    args = parser.parse_args()
    gt, sub = scene(args.frames)
    tokens = list(gt)

    per_frame = []
    for t in tokens:
        g, s = {t: gt[t]}, {'results': {t: sub['results'][t]}}
        start = time.perf_counter()
        evaluate_centerline(g, s)
        per_frame.append((time.perf_counter() - start) * 1e3)
    start = time.perf_counter()
    metrics = evaluate_centerline(gt, sub)
    whole = (time.perf_counter() - start) * 1e3 / len(tokens)
    tracemalloc.start()  # timed separately: tracing slows allocation down
    evaluate_centerline(gt, sub)
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()

    ref = []
    for t in tokens[: args.reference_frames]:
        start = time.perf_counter()
        python_frame(gt[t], sub['results'][t])
        ref.append((time.perf_counter() - start) * 1e3)
    devkit = []
    if args.devkit_frames > 0 and os.path.exists(args.devkit_python):
        devkit = devkit_ms_per_frame(args.devkit_python, gt, sub, tokens[: args.devkit_frames])

    median = statistics.median(per_frame)
    n = len(tokens)
    print(f'frames: {n} x (50 GT, 300 pred) lanes, 1 thread')
    print('metrics: ' + ', '.join(f'{k}={v:.4f}' for k, v in metrics.items()))
    print(f'median ms/frame (frame scored alone): {median:.2f}')
    print(f'ms/frame ({n}-frame evaluation / {n}): {whole:.2f}')
    print(f'peak traced memory ({n}-frame evaluation): {peak / 2**20:.1f} MiB')
    if devkit:
        ours_same = statistics.median(per_frame[: len(devkit)])
        print(f'real devkit (openlanev2 2.1.0) evaluate(), frame alone: {statistics.median(devkit):.0f} ms/frame '
              f'(median of {len(devkit)} frames; ours on the same frames {ours_same:.2f})')
        print(f'speed-up vs real devkit (median devkit / median ours): {statistics.median(devkit) / median:.0f}x')
    else:
        print(f'real devkit: not timed ({args.devkit_python} missing; build it with `make devkit`)')
    if ref:
        print(f'pure-Python strawman distance stage (ours, not the devkit): {statistics.median(ref):.0f} ms/frame '
              f'(median of {len(ref)} frames)')
        print(f'speed-up vs pure-Python strawman (overstates the gain over the devkit): '
              f'{statistics.median(ref) / median:.0f}x')


if __name__ == '__main__':
    main()

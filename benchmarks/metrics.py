"""Benchmark of the centerline metrics: 100 frames, 50 GT x 300 predicted lanes each.

Run single-threaded:  .venv/bin/python benchmarks/metrics.py
Prints the median ms per frame (each frame scored on its own, and the full
100-frame evaluation / 100), the peak traced memory, and the speed-up over a
pure-Python reference of the devkit's distance stage (Chamfer mask + DP Fréchet
per pair), timed on a few frames.
"""

import os

for var in ('OMP_NUM_THREADS', 'OPENBLAS_NUM_THREADS', 'MKL_NUM_THREADS'):
    os.environ[var] = '1'

import argparse
import statistics
import time
import tracemalloc

import numpy as np

from hgeo.metrics import evaluate_centerline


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


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument('--frames', type=int, default=100)
    parser.add_argument('--reference-frames', type=int, default=3)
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

    median = statistics.median(per_frame)
    print(f'frames: {len(tokens)} x (50 GT, 300 pred) lanes, 1 thread')
    print('metrics: ' + ', '.join(f'{k}={v:.4f}' for k, v in metrics.items()))
    print(f'median ms/frame (frame scored alone): {median:.2f}')
    print(f'ms/frame (100-frame evaluation / 100): {whole:.2f}')
    print(f'peak traced memory (100-frame evaluation): {peak / 2**20:.1f} MiB')
    print(f'pure-Python reference distance stage: {statistics.median(ref):.0f} ms/frame '
          f'(median of {len(ref)} frames)')
    print(f'speed-up vs reference: {statistics.median(ref) / median:.0f}x')


if __name__ == '__main__':
    main()

"""Parity of hgeo.metrics with the official OpenLane-V2 devkit (openlanev2==2.1.0).

    .venv/bin/python benchmarks/devkit_parity.py [--cases 300] [--seed 0]
        [--devkit-python .venv-devkit/bin/python] [--no-real] [--timing-frames 5]

Generates seeded random evaluation cases (centerline and lane-segment), writes
GT and submission pickles in the official formats, scores each case with
`hgeo.metrics` in-process and with the devkit in a subprocess
(`benchmarks/_devkit_eval.py` under the devkit's Python 3.8 / numpy 1.23),
and prints, per metric, the max absolute difference over all cases and the
seed of the worst case, then ms/frame of both evaluators.

Tie order. Where confidences are equal, the devkit's result can depend on the
order `np.argsort` (default, unstable kind) puts equal keys in, and that order
differs between numpy 1.23 and numpy 2.x (SIMD sorts); see docs/metrics.md.
Every random case is therefore also scored by hgeo.metrics with the ties of
every default-kind argsort broken in several other orders. A case whose
metrics change is "tie-order dependent": it is counted, scored against the
devkit for information, and excluded from the parity numbers; the harness
draws further seeds until `--cases` tie-order independent cases were compared.

Also scored (unless --no-real): generated data (`simdata generate crossroad`)
with oracle submissions (perfect, shifted, with dropped lanes and random
confidences), and a timing scene of benchmark size (50 GT x 300 predicted
lanes per frame, `benchmarks/metrics.py`'s scene).

Exit status: 0 when every compared metric is within --tolerance (1e-6), 1 otherwise.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import pickle
import subprocess
import sys
import tempfile
import time

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)
sys.path.insert(0, ROOT)
sys.path.insert(0, HERE)

from hgeo.metrics import evaluate_centerline, evaluate_lanesegment
from hgeo.metrics.oracle import oracle_submission

CENTERLINE_KEYS = ('DET_l', 'DET_t', 'TOP_ll', 'TOP_lt', 'OLS')
LANESEG_KEYS = ('AP_ls', 'AP_ped', 'mAP', 'TOP_lsls', 'DET_a', 'DET_t', 'TOP_lste', 'UniScore')
SUBMISSION_META = {'method': 'parity', 'e-mail': 'parity@example.com', 'institution / company': 'hgeo',
                   'country / region': 'DE', 'authors': ['hgeo']}
TIE_VARIANTS = 4


# ------------------------------------------------------------------ geometry

def _curve(rng, far: bool, n_raw: int, n_out: int, step: int | None) -> np.ndarray:
    """A smooth lane-like 3-D curve; `step` subsamples n_raw points ([::20] of 201), else n_out points."""
    if far:
        r = rng.uniform(50, 100)
        ang = rng.uniform(-np.pi, np.pi)
        start = np.array([r * np.cos(ang), r * np.sin(ang), rng.uniform(-1, 1)])
    else:
        start = np.array([rng.uniform(-20, 20), rng.uniform(-12, 12), rng.uniform(-0.5, 0.5)])
    length = rng.uniform(5, 40)
    heading = rng.uniform(-np.pi, np.pi)
    curvature = rng.choice([0.0, rng.uniform(-0.05, 0.05)])
    s = np.linspace(0, length, n_raw if step else n_out)
    theta = heading + curvature * s
    ds = np.diff(s, prepend=0)
    xy = start[:2] + np.stack([np.cumsum(np.cos(theta) * ds), np.cumsum(np.sin(theta) * ds)], 1)
    z = start[2] + rng.uniform(-0.02, 0.02) * s
    pts = np.concatenate([xy, z[:, None]], 1)
    if step:
        pts = pts[::step]
    return pts.astype(np.float32)


def _lateral(points: np.ndarray, offset: float) -> np.ndarray:
    d = np.gradient(points[:, :2].astype(np.float64), axis=0)
    normal = np.stack([-d[:, 1], d[:, 0]], 1) / np.maximum(np.linalg.norm(d, axis=1, keepdims=True), 1e-9)
    out = points.astype(np.float64).copy()
    out[:, :2] += offset * normal
    return out


def _perturb(rng, points: np.ndarray, kind: str) -> np.ndarray:
    """A prediction derived from a GT polyline."""
    p = points.astype(np.float64)
    if kind == 'noisy':
        p = p + rng.normal(0, rng.choice([0.05, 0.3, 0.8, 1.5]), p.shape)
    elif kind == 'shifted':
        p = _lateral(p, rng.choice([-1, 1]) * rng.uniform(0.3, 3.6))
    elif kind == 'reversed':
        p = p[::-1] + rng.normal(0, 0.1, p.shape)
    elif kind == 'resampled':  # other point count, same curve
        n = int(rng.integers(1, 21))
        t = np.linspace(0, len(p) - 1, n)
        p = np.stack([np.interp(t, np.arange(len(p)), p[:, k]) for k in range(3)], 1)
    return p


def _pred_dtype(rng, arr):
    return np.asarray(arr, dtype=np.float32 if rng.random() < 0.8 else np.float64)


def _confidences(rng, n: int, tie_mode: str) -> list:
    if tie_mode == 'distinct':
        return [float(c) for c in rng.random(n)]
    levels = {'few': [0.3, 0.6, 0.9], 'many': [0.1, 0.25, 0.5, 0.5, 0.75, 0.9, 1.0], 'all': [1.0]}[tie_mode]
    out = [float(rng.choice(levels)) if rng.random() < 0.8 else float(rng.random()) for _ in range(n)]
    if rng.random() < 0.3:
        out = [np.float32(c) for c in out]
    return out


def _topology_pred(rng, shape) -> np.ndarray:
    m = rng.random(shape)
    mode = rng.integers(0, 3)
    if mode == 1:  # coarse levels: ties and exact 0.5
        m = rng.choice([0.0, 0.2, 0.5, 0.7, 0.9, 1.0], size=shape)
    elif mode == 2:
        m[rng.random(shape) < 0.2] = 0.5
    return m.astype(np.float32 if rng.random() < 0.5 else np.float64)


def _topology_gt(rng, shape, density=None) -> np.ndarray:
    density = rng.uniform(0.05, 0.4) if density is None else density
    return (rng.random(shape) < density).astype(np.int8)


def _te_gt(rng, k: int, attrs) -> list:
    out = []
    for i in range(k):
        x, y = rng.uniform(0, 1800), rng.uniform(0, 1300)
        w, h = rng.uniform(15, 200), rng.uniform(15, 200)
        if rng.random() < 0.3:
            x, y, w, h = np.round([x, y, w, h])
        out.append({'id': f'te{i}', 'category': int(rng.integers(1, 3)), 'attribute': int(rng.choice(attrs)),
                    'points': np.float32([[x, y], [x + w, y + h]])})
    return out


def _te_pred(rng, gts: list, attrs, n: int, tie_mode: str) -> list:
    out = []
    conf = _confidences(rng, n, tie_mode)
    for i in range(n):
        if gts and rng.random() < 0.75:
            g = gts[int(rng.integers(len(gts)))]
            (x1, y1), (x2, y2) = g['points'].astype(np.float64)
            w, h = x2 - x1, y2 - y1
            kind = rng.integers(0, 3)
            if kind == 0:    # around IoU 0.25: shift by ~0.6 of the width
                f = rng.uniform(0.5, 0.7)
                box = [[x1 + f * w, y1], [x2 + f * w, y2]]
            elif kind == 1:  # jitter
                j = rng.normal(0, 0.15, 4) * [w, h, w, h]
                box = [[x1 + j[0], y1 + j[1]], [x2 + j[2], y2 + j[3]]]
            else:            # exact copy
                box = [[x1, y1], [x2, y2]]
            attr = g['attribute'] if rng.random() < 0.8 else int(rng.choice(attrs))
        else:
            x, y = rng.uniform(0, 1800), rng.uniform(0, 1300)
            box = [[x, y], [x + rng.uniform(15, 200), y + rng.uniform(15, 200)]]
            attr = int(rng.choice(attrs))
        box = np.asarray(box)
        box = np.concatenate([box.min(0, keepdims=True), box.max(0, keepdims=True)])
        out.append({'id': f'pte{i}', 'category': int(rng.integers(1, 3)), 'attribute': attr,
                    'points': _pred_dtype(rng, box), 'confidence': conf[i]})
    return out


def _counts(rng, hi: int) -> int:
    return 0 if rng.random() < 0.12 else int(rng.integers(1, hi + 1))


# ------------------------------------------------------------------ random cases

def _frame_layout(rng):
    far_prob = rng.choice([0.0, 0.3, 0.7])
    tie_mode = str(rng.choice(['distinct', 'few', 'many', 'all']))
    attrs = rng.choice(13, size=int(rng.integers(1, 5)), replace=False).tolist()
    return far_prob, tie_mode, attrs


def _lane_preds(rng, gt_lines: list, n: int, make_random):
    """Predicted polylines (dicts of arrays) derived from GT lines or random."""
    out = []
    for _ in range(n):
        if gt_lines and rng.random() < 0.75:
            src = gt_lines[int(rng.integers(len(gt_lines)))]
            kind = str(rng.choice(['noisy', 'noisy', 'shifted', 'reversed', 'resampled', 'copy']))
            out.append({k: _pred_dtype(rng, _perturb(rng, v, kind)) for k, v in src.items()})
        else:
            out.append({k: _pred_dtype(rng, v) for k, v in make_random().items()})
    return out


def centerline_case(seed: int):
    rng = np.random.default_rng(seed)
    gt, results = {}, {}
    far_prob, tie_mode, attrs = _frame_layout(rng)
    for f in range(int(rng.integers(1, 5))):
        token = ('val', f'{seed:06d}', str(1000 + f))
        n_gt, n_pred = _counts(rng, 10), _counts(rng, 16)
        k_gt = 0 if rng.random() < 0.3 else int(rng.integers(1, 6))
        k_pred = 0 if rng.random() < 0.15 else int(rng.integers(1, 8))
        lanes = [_curve(rng, rng.random() < far_prob, 201, 11, 20) for _ in range(n_gt)]
        if n_gt > 1 and rng.random() < 0.1:  # a duplicated GT lane: equal distances, first index wins
            lanes[-1] = lanes[0].copy()
        tes = _te_gt(rng, k_gt, attrs)
        gt[token] = {'annotation': {
            'lane_centerline': [{'id': f'l{i}', 'points': p, 'is_intersection_or_connector': False}
                                for i, p in enumerate(lanes)],
            'traffic_element': tes,
            'topology_lclc': _topology_gt(rng, (n_gt, n_gt)),
            'topology_lcte': _topology_gt(rng, (n_gt, k_gt)),
        }}
        preds = _lane_preds(rng, [{'points': p} for p in lanes], n_pred,
                            lambda: {'points': _curve(rng, rng.random() < far_prob, 201, 11, 20)})
        conf = _confidences(rng, n_pred, tie_mode)
        pte = _te_pred(rng, tes, attrs, k_pred, tie_mode)
        results[token] = {'predictions': {
            'lane_centerline': [{'id': f'p{i}', 'points': p['points'], 'confidence': c}
                                for i, (p, c) in enumerate(zip(preds, conf))],
            'traffic_element': pte,
            'topology_lclc': _topology_pred(rng, (n_pred, n_pred)),
            'topology_lcte': _topology_pred(rng, (n_pred, k_pred)),
        }}
    return gt, dict(SUBMISSION_META, results=results)


def _segment(rng, far: bool) -> dict:
    center = _curve(rng, far, 10, 10, None)
    half = rng.uniform(1.5, 2.2)
    return {'centerline': center,
            'left_laneline': _lateral(center, half).astype(np.float32),
            'right_laneline': _lateral(center, -half).astype(np.float32)}


def _area(rng, far: bool, category: int) -> np.ndarray:
    """A 20-point area: a closed ped-crossing ring (first point repeated) or an open boundary."""
    if category == 1:
        c = _curve(rng, far, 2, 2, None)[0].astype(np.float64)
        w, h, a = rng.uniform(3, 8), rng.uniform(2, 5), rng.uniform(-np.pi, np.pi)
        corners = np.array([[-w, -h], [w, -h], [w, h], [-w, h], [-w, -h]]) / 2
        rot = np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])
        ring = corners @ rot.T + c[:2]
        seg = np.linalg.norm(np.diff(ring, axis=0), axis=1)
        arc = np.concatenate([[0], np.cumsum(seg)])
        at = np.linspace(0, arc[-1], 20)
        xy = np.stack([np.interp(at, arc, ring[:, 0]), np.interp(at, arc, ring[:, 1])], 1)
        xy[-1] = xy[0]
        return np.concatenate([xy, np.full((20, 1), c[2])], 1).astype(np.float32)
    return _curve(rng, far, 20, 20, None)


def lanesegment_case(seed: int):
    rng = np.random.default_rng(seed)
    gt, results = {}, {}
    far_prob, tie_mode, attrs = _frame_layout(rng)
    for f in range(int(rng.integers(1, 5))):
        token = ('val', f'{seed:06d}', str(1000 + f))
        n_gt, n_pred = _counts(rng, 10), _counts(rng, 16)
        k_gt = 0 if rng.random() < 0.3 else int(rng.integers(1, 6))
        k_pred = 0 if rng.random() < 0.15 else int(rng.integers(1, 8))
        a_gt, a_pred = _counts(rng, 6), _counts(rng, 8)
        segs = [_segment(rng, rng.random() < far_prob) for _ in range(n_gt)]
        areas = [(int(c), _area(rng, rng.random() < far_prob, int(c))) for c in rng.integers(1, 3, a_gt)]
        tes = _te_gt(rng, k_gt, attrs)
        gt[token] = {'annotation': {
            'lane_segment': [dict(s, id=f'ls{i}', left_laneline_type=int(rng.integers(0, 3)),
                                  right_laneline_type=int(rng.integers(0, 3)), is_intersection_or_connector=False)
                             for i, s in enumerate(segs)],
            'area': [{'id': f'a{i}', 'category': c, 'points': p} for i, (c, p) in enumerate(areas)],
            'traffic_element': tes,
            'topology_lsls': _topology_gt(rng, (n_gt, n_gt)),
            'topology_lste': _topology_gt(rng, (n_gt, k_gt)),
        }}
        preds = _lane_preds(rng, segs, n_pred, lambda: _segment(rng, rng.random() < far_prob))
        conf = _confidences(rng, n_pred, tie_mode)
        pareas, aconf = [], _confidences(rng, a_pred, tie_mode)
        for i in range(a_pred):
            if areas and rng.random() < 0.75:
                c, p = areas[int(rng.integers(len(areas)))]
                kind = str(rng.choice(['noisy', 'shifted', 'reversed', 'copy']))
                if kind == 'noisy':
                    q = p + rng.normal(0, rng.choice([0.1, 0.4, 1.0]), p.shape)
                elif kind == 'shifted':
                    q = p + np.r_[rng.normal(0, 0.8, 2), 0]
                else:
                    q = _perturb(rng, p, kind)
                if rng.random() < 0.15:  # another point count
                    q = _perturb(rng, q, 'resampled')
                if rng.random() < 0.2:
                    c = 3 - c
            else:
                c = int(rng.integers(1, 3))
                q = _area(rng, rng.random() < far_prob, c)
            pareas.append({'id': f'pa{i}', 'category': c, 'points': _pred_dtype(rng, q), 'confidence': aconf[i]})
        pte = _te_pred(rng, tes, attrs, k_pred, tie_mode)
        results[token] = {'predictions': {
            'lane_segment': [dict(p, id=f'p{i}', confidence=c) for i, (p, c) in enumerate(zip(preds, conf))],
            'area': pareas,
            'traffic_element': pte,
            'topology_lsls': _topology_pred(rng, (n_pred, n_pred)),
            'topology_lste': _topology_pred(rng, (n_pred, k_pred)),
        }}
    return gt, dict(SUBMISSION_META, results=results)


# ------------------------------------------------------------------ ours

def ours(benchmark: str, gt: dict, sub: dict) -> dict:
    if benchmark == 'centerline':
        return evaluate_centerline(gt, sub)
    out = evaluate_lanesegment(gt, sub)
    return {k: out[k] for k in LANESEG_KEYS}


@contextlib.contextmanager
def tie_order(seed: int):
    """Break the ties of every default-kind 1-D `np.argsort` in another order (seed 0: reversed)."""
    original = np.argsort
    rng = np.random.default_rng(seed)

    def argsort(a, axis=-1, kind=None, order=None, **kw):
        arr = np.asarray(a)
        if kind is not None or order is not None or kw or arr.ndim != 1:
            return original(a, axis=axis, kind=kind, order=order, **kw)
        second = np.arange(len(arr))[::-1] if seed == 0 else rng.permutation(len(arr))
        return np.lexsort((second, arr))

    np.argsort = argsort
    try:
        yield
    finally:
        np.argsort = original


@contextlib.contextmanager
def stable_argsort():
    """Every default-kind `np.argsort` stable (`_devkit_eval.py` does the same to the devkit)."""
    original = np.argsort

    def argsort(a, axis=-1, kind=None, order=None, **kw):
        return original(a, axis=axis, kind='stable' if kind is None else kind, order=order, **kw)

    np.argsort = argsort
    try:
        yield
    finally:
        np.argsort = original


def tie_dependent(benchmark: str, gt: dict, sub: dict, base: dict) -> bool:
    """Whether other tie orders of the default-kind argsorts change any metric."""
    for v in range(TIE_VARIANTS):
        with tie_order(v):
            other = ours(benchmark, gt, sub)
        if any(abs(other[k] - base[k]) > 1e-12 for k in base):
            return True
    return False


def has_ties(sub: dict) -> bool:
    """Whether equal confidences occur among the predictions the devkit pools for one AP."""
    preds = [r['predictions'] for r in sub['results'].values()]
    for key in ('lane_centerline', 'lane_segment', 'area', 'traffic_element'):
        conf = [float(x['confidence']) for p in preds for x in p.get(key, [])]
        if len(set(conf)) < len(conf):
            return True
    return False


def timed_ours(benchmark, gt, sub):
    start = time.perf_counter()
    out = ours(benchmark, gt, sub)
    return out, time.perf_counter() - start


# ------------------------------------------------------------------ devkit

def run_devkit(python: str, jobs: list, workdir: str, procs: int) -> dict:
    """Score jobs [(job_id, benchmark, gt_path, pred_path, argsort)] with the devkit; {job_id: result}."""
    chunks = [jobs[i::procs] for i in range(procs) if jobs[i::procs]]
    running = []
    env = dict(os.environ, OMP_NUM_THREADS='1', OPENBLAS_NUM_THREADS='1', MKL_NUM_THREADS='1')
    for i, chunk in enumerate(chunks):
        manifest = os.path.join(workdir, f'manifest{i}.json')
        out = os.path.join(workdir, f'devkit{i}.json')
        with open(manifest, 'w') as f:
            json.dump([{'id': c[0], 'benchmark': c[1], 'gt': c[2], 'pred': c[3], 'argsort': c[4]} for c in chunk], f)
        running.append((subprocess.Popen([python, os.path.join(HERE, '_devkit_eval.py'), manifest, out], env=env), out))
    results = {}
    for proc, out in running:
        if proc.wait() != 0:
            raise SystemExit(f'devkit evaluation failed with status {proc.returncode}')
        with open(out) as f:
            results.update({r['id']: r for r in json.load(f)})
    return results


def _dump(obj, path):
    with open(path, 'wb') as f:
        pickle.dump(obj, f)


# ------------------------------------------------------------------ real data

def real_cases(tmp: str, seed: int = 1):
    """Generated data (simdata crossroad, 2 segments x 6 frames) with oracle submissions.

    Perfect and shifted oracles keep the oracle's confidence 1.0 everywhere (all tied);
    the '-distinct' variants give every instance a distinct random confidence, and the
    '-randtopo' one random topology too.
    """
    out_dir = os.path.join(tmp, 'simdata')
    from simdata.invoke import generate

    generate('crossroad', out_dir, frames=6, segments=2, seed=seed, split='val', render=False, resume=False)
    meta = {k: v for k, v in SUBMISSION_META.items() if k != 'method'}
    rng = np.random.default_rng(seed)
    cases = []
    for benchmark, name in (('centerline', 'data_dict_subset_B_val.pkl'),
                            ('lanesegment', 'data_dict_subset_B_val_lanesegnet.pkl')):
        with open(os.path.join(out_dir, name), 'rb') as f:
            gt = pickle.load(f)
        lane_key = 'lane_centerline' if benchmark == 'centerline' else 'lane_segment'
        for shift in (0.0, 0.5, 1.5, 2.5, 3.2):
            sub = dict(oracle_submission(gt, benchmark, shift=shift), **meta)
            cases.append((f'real-{benchmark}-shift{shift}', benchmark, gt, sub))
            sub = dict(oracle_submission(gt, benchmark, shift=shift), **meta)
            for frame in sub['results'].values():
                p = frame['predictions']
                for item in p[lane_key] + p['traffic_element'] + p.get('area', []):
                    item['confidence'] = float(rng.random())
            cases.append((f'real-{benchmark}-shift{shift}-distinct', benchmark, gt, sub))
        sub = dict(oracle_submission(gt, benchmark, shift=0.7), **meta)
        for frame in sub['results'].values():
            p = frame['predictions']
            for item in p[lane_key] + p['traffic_element'] + p.get('area', []):
                item['confidence'] = float(rng.random())
            for key in [k for k in p if k.startswith('topology')]:
                p[key] = rng.random(p[key].shape)
        cases.append((f'real-{benchmark}-shift0.7-randtopo', benchmark, gt, sub))
    return cases


# ------------------------------------------------------------------ main

def _report_table(rows: list, keys, title: str) -> float:
    """rows: (label, ours, devkit). Prints max |diff| per metric and the worst case; returns the max."""
    print(f'\n{title}: {len(rows)} cases')
    worst_all = 0.0
    for k in keys:
        diffs = [(abs(o[k] - d[k]), s) for s, o, d in rows if k in d and k in o]
        if not diffs:
            continue
        diff, label = max(diffs, key=lambda x: x[0])
        worst_all = max(worst_all, diff)
        print(f'  {k:9s} max |ours - devkit| = {diff:.3e}   worst case: {label}')
    return worst_all


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--cases', type=int, default=300, help='random cases per benchmark')
    parser.add_argument('--seed', type=int, default=0, help='first case seed')
    parser.add_argument('--devkit-python', default=os.path.join(ROOT, '.venv-devkit', 'bin', 'python'))
    parser.add_argument('--benchmark', choices=['centerline', 'lanesegment', 'both'], default='both')
    parser.add_argument('--no-real', action='store_true', help='skip the generated-data cases')
    parser.add_argument('--timing-frames', type=int, default=5, help='frames of the 50 x 300 timing scene (0: skip)')
    parser.add_argument('--jobs', type=int, default=min(4, os.cpu_count() or 1), help='devkit subprocesses')
    parser.add_argument('--tolerance', type=float, default=1e-6)
    parser.add_argument('--json', help='write the per-case results here')
    args = parser.parse_args(argv)
    if not os.path.exists(args.devkit_python):
        print(f'devkit interpreter not found: {args.devkit_python} (build it with `make devkit`)', file=sys.stderr)
        return 2
    return run(args)


def build_cases(args, tmp):
    """[(case_id, group, label, benchmark, gt, sub)]."""
    benchmarks = ['centerline', 'lanesegment'] if args.benchmark == 'both' else [args.benchmark]
    makers = {'centerline': centerline_case, 'lanesegment': lanesegment_case}
    cases = []
    for benchmark in benchmarks:
        for seed in range(args.seed, args.seed + args.cases):
            gt, sub = makers[benchmark](seed)
            cases.append((f'{benchmark}-{seed}', f'random {benchmark}', seed, benchmark, gt, sub))
    if not args.no_real:
        for cid, benchmark, gt, sub in real_cases(tmp):
            if benchmark in benchmarks:
                cases.append((cid, 'generated data', cid, benchmark, gt, sub))
    if args.timing_frames > 0 and 'centerline' in benchmarks:
        from metrics import scene  # benchmarks/metrics.py
        gt, sub = scene(args.timing_frames)
        sub = dict(sub, **{k: v for k, v in SUBMISSION_META.items() if k != 'method'})
        cases.append(('timing-50x300', 'timing scene', 'timing-50x300', 'centerline', gt, sub))
    return cases


def run(args) -> int:
    keys = {'centerline': CENTERLINE_KEYS, 'lanesegment': LANESEG_KEYS}
    with tempfile.TemporaryDirectory(prefix='hgeo-parity-') as tmp:
        cases = build_cases(args, tmp)
        jobs, info = [], {}
        for cid, group, label, benchmark, gt, sub in cases:
            runs = [timed_ours(benchmark, gt, sub) for _ in range(3 if group == 'timing scene' else 1)]
            res, sec = runs[0][0], min(r[1] for r in runs)
            dependent = tie_dependent(benchmark, gt, sub, res) if group != 'timing scene' else False
            stable = None
            if dependent:
                with stable_argsort():
                    stable = ours(benchmark, gt, sub)
            info[cid] = {'group': group, 'label': label, 'benchmark': benchmark, 'ours': res, 'ours_stable': stable,
                             'seconds': sec, 'frames': len(gt), 'dependent': dependent, 'ties': has_ties(sub)}
            gp, pp = os.path.join(tmp, cid + '-gt.pkl'), os.path.join(tmp, cid + '-pred.pkl')
            _dump(gt, gp)
            _dump(sub, pp)
            jobs.append((cid, benchmark, gp, pp, 'default'))
            if dependent:
                jobs.append((cid + '#stable', benchmark, gp, pp, 'stable'))
        print(f'scoring {len(cases)} cases ({len(jobs)} runs) with the devkit '
              f'({args.devkit_python}, {args.jobs} processes) ...', flush=True)
        start = time.perf_counter()
        dev = run_devkit(args.devkit_python, jobs, tmp, args.jobs)
        print(f'devkit done in {time.perf_counter() - start:.0f} s')

    errors = {k: v['error'] for k, v in dev.items() if 'error' in v}
    for cid, err in sorted(errors.items()):
        print(f'  devkit error on {cid}: {err}')
    worst = 0.0
    groups = list(dict.fromkeys(c['group'] for c in info.values()))
    for group in groups:
        members = {c: v for c, v in info.items() if v['group'] == group and 'metrics' in dev.get(c, {})}
        bkeys = list(dict.fromkeys(k for v in members.values() for k in keys[v['benchmark']]))
        rows = []
        for c, v in members.items():
            if v['dependent'] and 'metrics' in dev.get(c + '#stable', {}):
                rows.append((v['label'], v['ours_stable'], dev[c + '#stable']['metrics']))
            elif not v['dependent']:
                rows.append((v['label'], v['ours'], dev[c]['metrics']))
        worst = max(worst, _report_table(rows, bkeys, group))
        dep = [v for v in members.values() if v['dependent']]
        ties = sum(v['ties'] for v in members.values())
        differ = [c for c, v in members.items() if v['dependent'] and any(
            abs(v['ours'][k] - dev[c]['metrics'][k]) > args.tolerance for k in keys[v['benchmark']])]
        print(f'  cases with tied lane/area/element confidences: {ties}; tie-order dependent: {len(dep)} '
              f'(compared with both evaluators\' argsorts made stable)')
        if dep:
            drows = [(v['label'], v['ours'], dev[c]['metrics']) for c, v in members.items() if v['dependent']]
            gap = max(abs(o[k] - d[k]) for _, o, d in drows for k in d if k in o)
            print(f'  with default argsorts (devkit numpy 1.23 vs ours numpy {np.__version__}), '
                  f'{len(differ)} of the {len(dep)} differ by > {args.tolerance:g} (max {gap:.3e})')
    print('\nms/frame (ours in-process, one thread; devkit evaluate() alone, F-score stubbed out):')
    for group in groups:
        for benchmark in ('centerline', 'lanesegment'):
            members = [(v, dev[c]) for c, v in info.items()
                       if v['group'] == group and v['benchmark'] == benchmark and 'metrics' in dev.get(c, {})]
            if not members:
                continue
            frames = sum(v['frames'] for v, _ in members)
            o = 1e3 * sum(v['seconds'] for v, _ in members) / frames
            d = 1e3 * sum(r['seconds'] for _, r in members) / frames
            print(f'  {group:26s} {benchmark:12s} {frames:5d} frames: ours {o:8.2f}, devkit {d:8.1f} '
                  f'-> speed-up {d / o:5.1f}x')
    if args.json:
        with open(args.json, 'w') as f:
            json.dump({c: dict(v, devkit=dev.get(c), devkit_stable=dev.get(c + '#stable')) for c, v in info.items()},
                      f, indent=1, default=float)
    ok = worst <= args.tolerance and not errors
    print(f'\nparity {"OK" if ok else "FAILED"}: max difference {worst:.3e} (tolerance {args.tolerance:g})')
    return 0 if ok else 1


if __name__ == '__main__':
    sys.exit(main())

"""Seeded evaluation cases for the parity check with the official OpenLane-V2 devkit
(`hgeo.metrics.devkit_parity`): GT and submission dicts in the official formats.

`random_cases` draws small centerline and lane-segment cases: smooth lane-like curves near and far
from the ego, predictions derived from the GT (noisy, shifted, reversed, resampled, copied) or random,
confidences with and without ties, traffic elements around the IoU threshold, random topology.
`generated_cases` scores generated data (`simdata generate crossroad`) with oracle submissions.
"""

from __future__ import annotations

import os
import pickle
from dataclasses import dataclass

import numpy as np

from hgeo.metrics.oracle import oracle_submission

SUBMISSION_META = {'method': 'parity', 'e-mail': 'parity@example.com', 'institution / company': 'hgeo',
                   'country / region': 'DE', 'authors': ['hgeo']}
BENCHMARKS = ('centerline', 'lanesegment')


@dataclass(frozen=True)
class Case:
    """One parity case.

    Attributes:
        id: unique name (also the stem of its pickles).
        group: the report's section (``random centerline``, ``generated data``, ...).
        label: how the report names the case (its seed for a random case).
        benchmark: ``centerline`` or ``lanesegment``.
        gt: ``{token: {'annotation': ...}}``, the official GT format.
        submission: the official submission (``results`` and the meta keys).
        timing: a timing case: ours is timed best of three and not checked for tie-order dependence.
    """

    id: str
    group: str
    label: str
    benchmark: str
    gt: dict
    submission: dict
    timing: bool = False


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


def _frame_counts(rng) -> tuple[int, int, int, int]:
    """(GT lanes, predicted lanes, GT traffic elements, predicted traffic elements) of one random frame."""
    n_gt, n_pred = _counts(rng, 10), _counts(rng, 16)
    k_gt = 0 if rng.random() < 0.3 else int(rng.integers(1, 6))
    k_pred = 0 if rng.random() < 0.15 else int(rng.integers(1, 8))
    return n_gt, n_pred, k_gt, k_pred


def centerline_case(seed: int) -> tuple[dict, dict]:
    """(GT, submission) of random centerline case ``seed``: 1 to 4 frames."""
    rng = np.random.default_rng(seed)
    gt, results = {}, {}
    far_prob, tie_mode, attrs = _frame_layout(rng)
    for f in range(int(rng.integers(1, 5))):
        token = ('val', f'{seed:06d}', str(1000 + f))
        n_gt, n_pred, k_gt, k_pred = _frame_counts(rng)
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


def lanesegment_case(seed: int) -> tuple[dict, dict]:
    """(GT, submission) of random lane-segment case ``seed``: 1 to 4 frames, with areas."""
    rng = np.random.default_rng(seed)
    gt, results = {}, {}
    far_prob, tie_mode, attrs = _frame_layout(rng)
    for f in range(int(rng.integers(1, 5))):
        token = ('val', f'{seed:06d}', str(1000 + f))
        n_gt, n_pred, k_gt, k_pred = _frame_counts(rng)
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


def random_cases(benchmarks=BENCHMARKS, first_seed: int = 0, count: int = 300) -> list[Case]:
    """``count`` seeded random cases per benchmark (seeds ``first_seed`` ...), group ``random <benchmark>``."""
    makers = {'centerline': centerline_case, 'lanesegment': lanesegment_case}
    cases = []
    for benchmark in benchmarks:
        for seed in range(first_seed, first_seed + count):
            gt, sub = makers[benchmark](seed)
            cases.append(Case(f'{benchmark}-{seed}', f'random {benchmark}', str(seed), benchmark, gt, sub))
    return cases


def generated_cases(workdir: str, seed: int = 1, benchmarks=BENCHMARKS) -> list[Case]:
    """Generated data (simdata crossroad, 2 segments x 6 frames, no render, into ``workdir/simdata``)
    with oracle submissions, group ``generated data``.

    Perfect and shifted oracles keep the oracle's confidence 1.0 everywhere (all tied);
    the '-distinct' variants give every instance a distinct random confidence, and the
    '-randtopo' one random topology too.
    """
    from simdata.invoke import generate

    out_dir = os.path.join(workdir, 'simdata')
    generate('crossroad', out_dir, frames=6, segments=2, seed=seed, split='val', render=False, resume=False)
    meta = {k: v for k, v in SUBMISSION_META.items() if k != 'method'}
    rng = np.random.default_rng(seed)
    cases = []

    def add(name, benchmark, gt, sub):
        if benchmark in benchmarks:
            cases.append(Case(name, 'generated data', name, benchmark, gt, sub))

    for benchmark, name in (('centerline', 'data_dict_subset_B_val.pkl'),
                            ('lanesegment', 'data_dict_subset_B_val_lanesegnet.pkl')):
        with open(os.path.join(out_dir, name), 'rb') as f:
            gt = pickle.load(f)
        lane_key = 'lane_centerline' if benchmark == 'centerline' else 'lane_segment'
        for shift in (0.0, 0.5, 1.5, 2.5, 3.2):
            sub = dict(oracle_submission(gt, benchmark, shift=shift), **meta)
            add(f'real-{benchmark}-shift{shift}', benchmark, gt, sub)
            sub = dict(oracle_submission(gt, benchmark, shift=shift), **meta)
            for frame in sub['results'].values():
                p = frame['predictions']
                for item in p[lane_key] + p['traffic_element'] + p.get('area', []):
                    item['confidence'] = float(rng.random())
            add(f'real-{benchmark}-shift{shift}-distinct', benchmark, gt, sub)
        sub = dict(oracle_submission(gt, benchmark, shift=0.7), **meta)
        for frame in sub['results'].values():
            p = frame['predictions']
            for item in p[lane_key] + p['traffic_element'] + p.get('area', []):
                item['confidence'] = float(rng.random())
            for key in [k for k in p if k.startswith('topology')]:
                p[key] = rng.random(p[key].shape)
        add(f'real-{benchmark}-shift0.7-randtopo', benchmark, gt, sub)
    return cases

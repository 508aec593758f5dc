"""Shared helpers: scene builders and a slow, loop-based reference of the devkit semantics.

The reference is written from the published semantics (docs/metrics.md), pair by
pair and prediction by prediction, so the vectorized code can be checked against it.
"""

from types import SimpleNamespace

import numpy as np
import pytest
from scipy.spatial.distance import cdist

EPS32 = np.finfo(np.float32).eps


def straight(x0, x1, y, n=11, z=0.0):
    """A straight lane along x at lateral offset y, float32 (n, 3)."""
    xs = np.linspace(x0, x1, n)
    return np.stack([xs, np.full(n, y), np.full(n, z)], axis=1).astype(np.float32)


def gt_frame(lanes, tes=(), lclc=None, lcte=None):
    n, k = len(lanes), len(tes)
    return {'annotation': {
        'lane_centerline': [{'id': str(i), 'points': p, 'is_intersection_or_connector': False}
                            for i, p in enumerate(lanes)],
        'traffic_element': [{'id': f't{i}', 'category': 1, 'attribute': a, 'points': np.asarray(b, np.float32)}
                            for i, (b, a) in enumerate(tes)],
        'topology_lclc': np.zeros((n, n), np.int8) if lclc is None else np.asarray(lclc, np.int8),
        'topology_lcte': np.zeros((n, k), np.int8) if lcte is None else np.asarray(lcte, np.int8),
    }}


def pred_frame(lanes, conf=None, tes=(), lclc=None, lcte=None):
    n, k = len(lanes), len(tes)
    conf = [1.0] * n if conf is None else conf
    return {'predictions': {
        'lane_centerline': [{'id': i, 'points': np.asarray(p, np.float64), 'confidence': c}
                            for i, (p, c) in enumerate(zip(lanes, conf))],
        'traffic_element': [{'id': 1000 + i, 'category': 1, 'attribute': a, 'points': np.asarray(b), 'confidence': c}
                            for i, (b, a, c) in enumerate(tes)],
        'topology_lclc': np.zeros((n, n)) if lclc is None else np.asarray(lclc, float),
        'topology_lcte': np.zeros((n, k)) if lcte is None else np.asarray(lcte, float),
    }}


def copy_as_prediction(gt):
    """GT as a perfect submission, confidence 1, GT topology."""
    results = {}
    for token, frame in gt.items():
        ann = frame['annotation']
        results[token] = pred_frame(
            [x['points'] for x in ann['lane_centerline']], None,
            [(t['points'], t['attribute'], 1.0) for t in ann['traffic_element']],
            ann['topology_lclc'], ann['topology_lcte'])
    return {'method': 'copy', 'results': results}


# ---------------------------------------------------------------- reference

def ref_frechet(a, b):
    n, m = len(a), len(b)
    ca = [[0.0] * m for _ in range(n)]
    for i in range(n):
        for j in range(m):
            d = float(np.sqrt(np.sum((np.asarray(a[i], float) - np.asarray(b[j], float)) ** 2)))
            if i == 0 and j == 0:
                ca[i][j] = d
            elif i == 0:
                ca[i][j] = max(ca[i][j - 1], d)
            elif j == 0:
                ca[i][j] = max(ca[i - 1][j], d)
            else:
                ca[i][j] = max(min(ca[i - 1][j], ca[i][j - 1], ca[i - 1][j - 1]), d)
    return ca[n - 1][m - 1]


def ref_chamfer(gt, pred):
    gt = np.asarray(gt, float)
    if (gt[0] == gt[-1]).all() and len(gt) > 1:
        gt = gt[:-1]
    d = cdist(np.asarray(pred, float), gt)
    return (d.min(-1).mean() + d.min(0).mean()) / 2


def ref_iou_distance(g, p):
    x1, y1 = max(p[0][0], g[0][0]), max(p[0][1], g[0][1])
    x2, y2 = min(p[1][0], g[1][0]), min(p[1][1], g[1][1])
    inter = max(x2 - x1, 0) * max(y2 - y1, 0)
    union = (p[1][0] - p[0][0]) * (p[1][1] - p[0][1]) + (g[1][0] - g[0][0]) * (g[1][1] - g[0][1]) - inter
    return 1 - inter / union


def ref_lane_matrix(gts, preds):
    out = np.full((len(gts), len(preds)), 1024.0)
    for i, g in enumerate(gts):
        # the devkit's ego distance is BLAS nrm2: for float32 GT the float64 norm rounded to float32
        r = max(0.5, 1 - 5e-3 * min(float(np.asarray(np.linalg.norm(np.asarray(p, np.float64)), np.asarray(p).dtype))
                                    for p in g))
        for j, p in enumerate(preds):
            if ref_chamfer(g, p) * r < 3.0:
                out[i, j] = ref_frechet(p, g) * r
    return out


def ref_tpfp(dist, conf, thr):
    tp = np.zeros(len(conf), np.float32)
    match = [None] * len(conf)
    if dist.shape[0] == 0 or len(conf) == 0:
        return tp, match
    covered = set()
    for i in np.argsort(-np.asarray(conf)):
        col = dist[:, i]
        g = int(np.argmin(col))
        if col[g] < thr and g not in covered:
            covered.add(g)
            tp[i] = 1
            match[i] = g
    return tp, match


def ref_ap(frames, thr):
    tps, confs, num_gts, matches = [], [], 0, []
    for dist, conf in frames:
        tp, match = ref_tpfp(dist, conf, thr)
        tps.append(tp)
        confs.append(conf)
        matches.append(match)
        num_gts += dist.shape[0]
    conf = np.hstack(confs)
    tp = np.hstack(tps)[np.argsort(-conf)]
    if len(tp) == num_gts == 0:
        return 1.0, matches
    ctp = np.cumsum(tp).astype(np.float32)
    cfp = np.cumsum(1 - tp).astype(np.float32)
    rec = (ctp / np.float32(num_gts if num_gts else EPS32)).astype(np.float32)
    prec = (ctp / np.maximum(ctp + cfp, EPS32)).astype(np.float32)
    ap = np.float32(0)
    for r in np.arange(0, 1 + 1e-3, 0.1):
        sel = prec[rec >= np.float32(r)]
        ap = np.float32(ap + (sel.max() if sel.size else 0))
    return float(ap / np.float32(11)), matches


def ref_vertex_ap(gt_row, pred_row):
    gts = {i for i, v in enumerate(gt_row) if v}
    cand = [(i, v) for i, v in enumerate(pred_row) if v > 0.5]
    if not gts and not cand:
        return 1.0
    if not gts or not cand:
        return 0.0
    conf = np.array([v for _, v in cand])
    ranked = [cand[k][0] for k in np.argsort(-conf)]
    hits, total = 0, 0.0
    for rank, idx in enumerate(ranked, 1):
        if idx in gts:
            hits += 1
            total += float(np.float32(hits) / np.float32(rank))
    return total / len(gts)


def ref_top(items):
    acc = []
    for gt, pred, rows, cols in items:
        if 0 in gt.shape:
            continue
        full = np.empty(gt.shape)
        for i in range(gt.shape[0]):
            for j in range(gt.shape[1]):
                full[i, j] = (1 - gt[i, j]) * (0.5 + float(EPS32))
        for pi, gi in enumerate(rows):
            for pj, gj in enumerate(cols):
                if gi is not None and gj is not None:
                    full[gi, gj] = pred[pi, pj]
        acc += [ref_vertex_ap(gt[i], full[i]) for i in range(gt.shape[0])]
        acc += [ref_vertex_ap(gt[:, j], full[:, j]) for j in range(gt.shape[1])]
    return float(np.mean(acc)) if acc else 0.0


def ref_centerline(gt, sub):
    tokens = list(gt)
    anns = [gt[t]['annotation'] for t in tokens]
    preds = [sub['results'][t]['predictions'] for t in tokens]
    lane_frames = [(ref_lane_matrix([x['points'] for x in a['lane_centerline']],
                                    [x['points'] for x in p['lane_centerline']]),
                    [x['confidence'] for x in p['lane_centerline']]) for a, p in zip(anns, preds)]
    te_d = [np.array([[ref_iou_distance(g['points'].astype(float), q['points']) for q in p['traffic_element']]
                      for g in a['traffic_element']]).reshape(len(a['traffic_element']), len(p['traffic_element']))
            for a, p in zip(anns, preds)]
    det, lane_matches = [], []
    for thr in (1.0, 2.0, 3.0):
        ap, m = ref_ap(lane_frames, thr)
        det.append(ap)
        lane_matches.append(m)
    det_t = []
    for attr in range(13):
        frames = []
        for a, p, d in zip(anns, preds, te_d):
            gk = [t['attribute'] == attr for t in a['traffic_element']]
            pk = [t['attribute'] == attr for t in p['traffic_element']]
            frames.append((d[np.array(gk, bool)][:, np.array(pk, bool)],
                           [t['confidence'] for t, k in zip(p['traffic_element'], pk) if k]))
        det_t.append(ref_ap(frames, 0.75)[0])
    _, te_match = ref_ap([(d, [t['confidence'] for t in p['traffic_element']]) for p, d in zip(preds, te_d)], 0.75)
    top_ll = ref_top((a['topology_lclc'], p['topology_lclc'], lane_matches[t][f], lane_matches[t][f])
                     for t in range(3) for f, (a, p) in enumerate(zip(anns, preds)))
    top_lt = ref_top((a['topology_lcte'], p['topology_lcte'], lane_matches[t][f], te_match[f])
                     for t in range(3) for f, (a, p) in enumerate(zip(anns, preds)))
    det_l, det_t = float(np.mean(det)), float(np.mean(det_t))
    return {'DET_l': det_l, 'DET_t': det_t, 'TOP_ll': top_ll, 'TOP_lt': top_lt,
            'OLS': float(np.mean([det_l, det_t, np.sqrt(top_ll), np.sqrt(top_lt)]))}


@pytest.fixture(scope="module")
def ref():
    return SimpleNamespace(frechet=ref_frechet, chamfer=ref_chamfer, lane_matrix=ref_lane_matrix,
                           centerline=ref_centerline, ap=ref_ap, top=ref_top)


@pytest.fixture(scope="module")
def build():
    return SimpleNamespace(straight=straight, gt_frame=gt_frame, pred_frame=pred_frame,
                           copy_as_prediction=copy_as_prediction)

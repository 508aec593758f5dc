"""Vectorized-map AP as MapTR / StreamMapNet report it: AP_ped, AP_div, AP_boun and mAP.

Format (ours; MapTR has no OpenLane-V2 submission format): each frame's
predictions are `{'vectors': [{'category': 'ped_crossing'|'divider'|'boundary',
'points': (n, 2|3), 'confidence': float}]}`. GT vectors come from the
lane-segment GT: dividers are the lane segments' left/right lanelines whose
type != 0, deduplicated (same points to 1 mm, either direction);
ped_crossing is area category 1, boundary is area category 2.

Protocol (MapTR `eval_map`): BEV (x, y) only; GT and predictions resampled to
100 points by arc length (a prediction that already has 100 points is kept,
one with < 2 points is skipped); candidate pairs are those whose 2 m
flat-cap/mitre buffers intersect (shapely), the rest score 100 m; a match is
Chamfer <= threshold for thresholds 0.5, 1.0, 1.5 m, greedy by score against
the nearest GT; AP is the area under the monotonised PR curve. A class AP is
the mean over thresholds; mAP is the mean over the three classes.
"""

from __future__ import annotations

import numpy as np
import shapely
from tqdm import tqdm

from .ap import ap_area
from .detection import detection_ap
from .distances import CHUNK_PAIRS, chamfer_from_distances, coord_major, point_distances
from .io import lanesegment_gt, load_ground_truth, load_submission
from .validation import VECTOR_CATEGORIES, check_submission

THRESHOLDS = (0.5, 1.0, 1.5)
NUM_SAMPLES = 100
BUFFER = 2.0
FAR = 100.0
KEYS = {'ped_crossing': 'AP_ped', 'divider': 'AP_div', 'boundary': 'AP_boun'}


def resample(points: np.ndarray, num: int = NUM_SAMPLES) -> np.ndarray:
    """Resample a polyline to `num` points equally spaced by 2-D arc length.

    Args:
        points: (n, D) with n >= 1; only x, y are used.

    Returns:
        float64 (num, 2).
    """
    xy = np.asarray(points, dtype=np.float64)[:, :2]
    seg = np.sqrt(np.sum(np.diff(xy, axis=0) ** 2, axis=1))
    arc = np.concatenate([[0.0], np.cumsum(seg)])
    at = np.linspace(0, arc[-1], num)
    if arc[-1] == 0:
        return np.repeat(xy[:1], num, axis=0)
    return np.stack([np.interp(at, arc, xy[:, 0]), np.interp(at, arc, xy[:, 1])], axis=1)


def gt_vectors(frame: dict) -> dict:
    """GT vectors of one normalized lane-segment frame, by category.

    Args:
        frame: from `io.lanesegment_gt`.

    Returns:
        {category: list of (n, 3) arrays}.
    """
    dividers, seen = [], set()
    for seg, types in zip(frame['segments'], frame['segment_types']):
        for line, kind in ((seg['left_laneline'], types[0]), (seg['right_laneline'], types[1])):
            if kind == 0:
                continue
            key = tuple(np.round(np.asarray(line, dtype=np.float64), 3).ravel())
            back = tuple(np.round(np.asarray(line, dtype=np.float64)[::-1], 3).ravel())
            if key in seen or back in seen:
                continue
            seen.add(key)
            dividers.append(line)
    areas = frame['areas']
    return {
        'ped_crossing': [a for a, c in zip(areas, frame['area_cat']) if c == 1],
        'divider': dividers,
        'boundary': [a for a, c in zip(areas, frame['area_cat']) if c == 2],
    }


def chamfer_candidates(gts: np.ndarray, preds: np.ndarray) -> np.ndarray:
    """2-D Chamfer matrix where the lines' 2 m buffers intersect, FAR elsewhere.

    Args:
        gts: (G, N, 2) resampled GT.
        preds: (P, N, 2) resampled predictions.

    Returns:
        float64 (G, P).
    """
    out = np.full((len(gts), len(preds)), FAR)
    if len(gts) == 0 or len(preds) == 0:
        return out
    def buffers(lines):
        return shapely.buffer(shapely.linestrings(lines), BUFFER, cap_style='flat', join_style='mitre')
    tree = shapely.STRtree(buffers(preds))
    gi, pj = tree.query(buffers(gts), predicate='intersects')
    gts, preds = coord_major(gts), coord_major(preds)
    rows_g = np.full(gts.shape[2], gts.shape[1])
    cols_p = np.full(preds.shape[2], preds.shape[1])
    for s in range(0, len(gi), CHUNK_PAIRS // 16):
        sg, sp = gi[s:s + CHUNK_PAIRS // 16], pj[s:s + CHUNK_PAIRS // 16]
        out[sg, sp] = chamfer_from_distances(point_distances(gts[:, :, sg], preds[:, :, sp]), rows_g[sg], cols_p[sp])
    return out


def _pred_lines(frame: dict, category: str):
    lines, conf = [], []
    for pts, cat, c in zip(frame['points'], frame['category'], frame['confidence']):
        if cat != category or len(pts) < 2:
            continue
        lines.append(pts[:, :2] if len(pts) == NUM_SAMPLES else resample(pts))
        conf.append(c)
    return np.array(lines).reshape(-1, NUM_SAMPLES, 2), conf


def evaluate_vectormap(gt, pred, *, progress: bool = False) -> dict:
    """Score vector-map predictions with MapTR's Chamfer AP.

    Args:
        gt: lane-segment GT `.pkl`, dataset directory, or loaded dict.
        pred: submission whose frames hold 'vectors' (see module docstring).
        progress: show a tqdm bar.

    Returns:
        {'AP_ped', 'AP_div', 'AP_boun', 'mAP'} as floats.

    Raises:
        SubmissionError: malformed submission (names token and field).
        GroundTruthError: unreadable or malformed GT.
    """
    gt = load_ground_truth(gt, 'vectormap')
    tokens = list(gt)
    preds = check_submission(load_submission(pred), tokens, 'vectormap')
    frames = {c: [] for c in VECTOR_CATEGORIES}
    for token in tqdm(tokens, desc='distances', disable=not progress, leave=False):
        vectors = gt_vectors(lanesegment_gt(gt, token))
        for cat in VECTOR_CATEGORIES:
            g = np.array([resample(v) for v in vectors[cat]]).reshape(-1, NUM_SAMPLES, 2)
            p, conf = _pred_lines(preds[token], cat)
            frames[cat].append((chamfer_candidates(g, p), conf))
    out = {}
    for cat in VECTOR_CATEGORIES:
        aps, _ = detection_ap(frames[cat], THRESHOLDS, ap_fn=ap_area, inclusive=True)
        out[KEYS[cat]] = float(np.asarray(aps, dtype=np.float64).mean())
    out['mAP'] = float(np.mean([out[k] for k in KEYS.values()]))
    return out

"""Vectorized-map AP as MapTR / StreamMapNet report it: AP_ped, AP_div, AP_boun and mAP.

Format (ours; MapTR has no OpenLane-V2 submission format): each frame's
predictions are `{'vectors': [{'category': 'ped_crossing'|'divider'|'boundary',
'points': (n, 2|3), 'confidence': float}]}`. GT vectors come from the
lane-segment GT: dividers are the marked lanelines (type != 0) that separate
two lanes, one instance per divider (see `divider_lines`); ped_crossing is
area category 1, boundary is area category 2.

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

from simdata.geometry import distance_to_polyline

from .ap import ap_area
from .detection import detection_ap
from .distances import CHUNK_PAIRS, chamfer_from_distances, coord_major, point_distances
from .io import lanesegment_gt, load_pair, value_budget
from .validation import VECTOR_CATEGORIES, check_submission

THRESHOLDS = (0.5, 1.0, 1.5)
NUM_SAMPLES = 100
BUFFER = 2.0
FAR = 100.0
DIVIDER_TOL = 0.6  # m: two lanelines coincide where they are this close (lanes are ~3 m wide)
DIVIDER_DUP_TOL = 1.0  # m: a group member this close to the lines kept is a copy (curved copies drift)
DIVIDER_SHARED = 0.5  # of the shorter line: shared by two lanes
DIVIDER_COVERED = 0.9  # of a group member: a duplicate of the lines kept
DIVIDER_STEP = 0.5  # m between the samples of a laneline
DIVIDER_JOIN = 0.6  # m: a divider that ends where another starts continues it
DIVIDER_TURN = 0.7  # cos of the largest turn (about 45 deg) where two dividers join
DIVIDER_MIN_LENGTH = 2.0  # m: shorter dividers (slivers clipped at the BEV edge) are dropped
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


def _dense(line: np.ndarray, step: float = DIVIDER_STEP) -> np.ndarray:
    """(x, y) samples of a polyline about every `step` metres (at least 2, ends included)."""
    xy = np.asarray(line, dtype=np.float64)[:, :2]
    length = float(np.sum(np.sqrt(np.sum(np.diff(xy, axis=0) ** 2, axis=1))))
    return resample(xy, max(2, int(np.ceil(length / step)) + 1))


def _covered(samples: np.ndarray, line: np.ndarray, tol: float = DIVIDER_TOL) -> float:
    """Fraction of `samples` within `tol` of polyline `line`."""
    return float(np.mean(distance_to_polyline(samples, line) < tol))


def divider_lines(frame: dict) -> list:
    """The divider instances of one normalized lane-segment frame (rule in docs/metrics.md).

    A laneline with type != 0 is a divider when it separates two lanes: at least
    `DIVIDER_SHARED` of the shorter of it and a laneline of another lane segment (of
    any type: a junction connector's unmarked line counts as a neighbour) lie within
    `DIVIDER_TOL` of the other one, in either direction (same-direction neighbours share
    a right/left line; the two innermost lanes of a two-way road share their left lines,
    in opposite directions). A laneline shared with no other segment lies on the road
    edge and is a boundary, not a divider. Shared lanelines are
    merged: in each group of lines linked by sharing, the longest is kept, and another
    member only if less than `DIVIDER_COVERED` of it lies within `DIVIDER_TOL` of the
    lines already kept (a piece that extends the divider elsewhere).

    Args:
        frame: from `io.lanesegment_gt`.

    Returns:
        list of (n, 3) laneline arrays, one per divider.
    """
    lines, source, marked = [], [], []
    for s, seg in enumerate(frame['segments']):
        for line, kind in zip((seg['left_laneline'], seg['right_laneline']), frame['segment_types'][s]):
            lines.append(line)
            source.append(s)
            marked.append(kind != 0)
    n = len(lines)
    dense = [_dense(x) for x in lines]
    lo = np.array([d.min(axis=0) for d in dense]).reshape(n, 2) - DIVIDER_TOL
    hi = np.array([d.max(axis=0) for d in dense]).reshape(n, 2) + DIVIDER_TOL
    length = np.array([np.sum(np.sqrt(np.sum(np.diff(d, axis=0) ** 2, axis=1))) for d in dense])
    parent = list(range(n))

    def root(i):
        while parent[i] != i:
            parent[i] = parent[parent[i]]
            i = parent[i]
        return i

    shared = np.zeros(n, dtype=bool)
    for i in range(n):
        for j in range(i + 1, n):
            if not (marked[i] or marked[j]) or source[i] == source[j] \
                    or np.any(lo[i] > hi[j]) or np.any(lo[j] > hi[i]):
                continue
            short, other = (i, j) if length[i] <= length[j] else (j, i)
            if _covered(dense[short], dense[other]) >= DIVIDER_SHARED:
                shared[i] = shared[j] = True
                if marked[i] and marked[j]:
                    parent[root(i)] = root(j)
    shared &= np.array(marked, dtype=bool)
    groups = {}
    for i in np.flatnonzero(shared):
        groups.setdefault(root(i), []).append(i)
    out = []
    for members in groups.values():
        kept = []
        for i in sorted(members, key=lambda k: (-length[k], k)):
            if not kept or max(_covered(dense[i], dense[k], DIVIDER_DUP_TOL) for k in kept) < DIVIDER_COVERED:
                kept.append(i)
        out += sorted(kept)
    chained = _chain([np.asarray(lines[i]) for i in sorted(out)])
    return [x for x in chained if _length(x) >= DIVIDER_MIN_LENGTH]


def _length(line: np.ndarray) -> float:
    xy = np.asarray(line, dtype=np.float64)[:, :2]
    return float(np.sum(np.hypot(*np.diff(xy, axis=0).T)))


def _ends(line: np.ndarray):
    """(point, outward unit tangent) of the start and of the end of a polyline, in (x, y)."""
    xy = np.asarray(line, dtype=np.float64)[:, :2]
    out = []
    for tip, inner in ((xy[0], xy[1:]), (xy[-1], xy[-2::-1])):
        away = tip - inner
        far = np.flatnonzero(np.hypot(away[:, 0], away[:, 1]) > 1e-6)
        t = away[far[0]] if len(far) else np.zeros(2)
        out.append((tip, t / max(np.hypot(*t), 1e-12)))
    return out


def _chain(lines: list) -> list:
    """Join dividers that continue each other: one ends within `DIVIDER_JOIN` of where the other
    starts, turning by less than about 45 degrees, and neither end has another such partner
    (a line shifting laterally, cut into lane segments, is one painted line)."""
    lines = list(lines)
    while True:
        ends = [_ends(x) for x in lines]
        cand = {}
        for i in range(len(lines)):
            for j in range(i + 1, len(lines)):
                for a in (0, 1):
                    for b in (0, 1):
                        (pa, ta), (pb, tb) = ends[i][a], ends[j][b]
                        if np.hypot(*(pa - pb)) < DIVIDER_JOIN and -float(ta @ tb) > DIVIDER_TURN:
                            cand.setdefault((i, a), []).append((j, b))
                            cand.setdefault((j, b), []).append((i, a))
        pair = next(((k, v[0]) for k, v in cand.items() if len(v) == 1 and len(cand[v[0]]) == 1), None)
        if pair is None:
            return lines
        (i, a), (j, b) = pair
        first = lines[i][::-1] if a == 0 else lines[i]
        second = lines[j] if b == 0 else lines[j][::-1]
        joined = np.concatenate([first, second[1:] if np.hypot(*(first[-1, :2] - second[0, :2])) < 1e-3 else second])
        lines = [x for k, x in enumerate(lines) if k not in (i, j)] + [joined]


def gt_vectors(frame: dict) -> dict:
    """GT vectors of one normalized lane-segment frame, by category.

    Args:
        frame: from `io.lanesegment_gt`.

    Returns:
        {category: list of (n, 3) arrays}.
    """
    areas = frame['areas']
    return {
        'ped_crossing': [a for a, c in zip(areas, frame['area_cat']) if c == 1],
        'divider': divider_lines(frame),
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


def evaluate_vectormap(gt, pred, *, split: str | None = 'auto', progress: bool = False) -> dict:
    """Score vector-map predictions with MapTR's Chamfer AP.

    Args:
        gt: lane-segment GT `.pkl`, dataset directory, or loaded dict.
        pred: submission whose frames hold 'vectors' (see module docstring).
        split: which GT split to score (see `io.load_pair`): 'auto' = the split all submission
            tokens share (all splits when mixed), None = all, or a name such as 'val'.
        progress: show a tqdm bar.

    Returns:
        {'AP_ped', 'AP_div', 'AP_boun', 'mAP'} as floats.

    Raises:
        SubmissionError: malformed submission (names token and field).
        GroundTruthError: unreadable or malformed GT.
    """
    gt, submission = load_pair(gt, pred, 'vectormap', split=split)
    tokens = list(gt)
    preds = check_submission(submission, tokens, 'vectormap', value_budget(pred))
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

"""Devkit-equivalent distance matrices with a cheap lossless prefilter.

The devkit computes, for every (GT, prediction) pair, the relaxed Chamfer
distance of the centerlines and evaluates the expensive distance only where it
is below 3 m, writing 1024 elsewhere. We reproduce that mask exactly, but avoid
computing the Chamfer distance of obviously distant pairs, in two lossless
stages: the distance between the two axis-aligned bounding boxes is a true lower
bound of every nearest-point distance, hence of the Chamfer mean; and, tighter,
each point's distance to the other polyline's box bounds that point's
nearest-point distance, so the means of those bound the Chamfer distance
(`chamfer_lower_bound`). A pair whose relaxed bound is clearly >= 3 m would be
masked by the devkit too.

For centerlines the devkit's mask loses nothing (Chamfer <= Fréchet). For lane
segments it does lose pairs (0.5 * (Fréchet + 2 Chamfer) can be < 3 m while the
centerline Chamfer is >= 3 m); we reproduce that loss on purpose, to give the
devkit's numbers.
"""

from __future__ import annotations

import numpy as np

from .distances import (
    CHUNK_PAIRS,
    chamfer_from_distances,
    closed_ring,
    coord_major,
    frechet_from_distances,
    pack_polylines,
    point_distances,
)

MASKED = 1024.0
MARGIN = 1e-6


def relaxation_factors(gt_lines: list) -> np.ndarray:
    """Ego-distance relaxation `max(0.5, 1 - 5e-3 * min_k ||gt_k||)` per GT.

    Args:
        gt_lines: G arrays (n, 3). The devkit takes each norm with
            `scipy.spatial.distance.euclidean`, i.e. BLAS `nrm2` in the points' dtype:
            for float32 points (the collected pkl) that is the float64 norm rounded
            to float32 (not a float32 sum of float32 squares), reproduced here.

    Returns:
        float64 (G,).
    """
    if len(gt_lines) == 0:
        return np.empty(0)
    arrs = [np.asarray(line) for line in gt_lines]
    starts = np.cumsum([0] + [len(a) for a in arrs[:-1]])
    pts = np.concatenate(arrs).astype(np.float64)
    ego = np.minimum.reduceat(np.sqrt((pts * pts).sum(axis=1)), starts)
    narrow = np.array([a.dtype == np.float32 for a in arrs])
    ego[narrow] = ego[narrow].astype(np.float32)
    return np.maximum(0.5, 1 - 5e-3 * ego)


def box_lower_bound(a: np.ndarray, la: np.ndarray, b: np.ndarray, lb: np.ndarray) -> np.ndarray:
    """Distance between the bounding boxes of every pair of packed polylines.

    Args:
        a: (G, L, D) packed GT; la: (G,) lengths (padding repeats real points, so unused).
        b: (P, M, D) packed predictions; lb: (P,).

    Returns:
        float64 (G, P), a lower bound of every point-to-point distance of the pair.
    """
    lo_a, hi_a = a.min(axis=1).T.copy(), a.max(axis=1).T.copy()
    lo_b, hi_b = b.min(axis=1).T.copy(), b.max(axis=1).T.copy()
    total = np.zeros((a.shape[0], b.shape[0]))
    for k in range(a.shape[2]):
        gap = np.maximum(lo_b[k][None, :] - hi_a[k][:, None], lo_a[k][:, None] - hi_b[k][None, :])
        np.maximum(gap, 0.0, out=gap)
        total += gap * gap
    return np.sqrt(total, out=total)


def _points_to_boxes(pts: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """Distance of every point of K polylines to the bounding box of its pair's other polyline.

    Args:
        pts: (D, L, K) coordinate-major points; lo, hi: (D, K) the other polylines' box corners.

    Returns:
        float64 (L, K), each a lower bound of that point's nearest-point distance.
    """
    total = np.zeros(pts.shape[1:])
    for k in range(pts.shape[0]):  # per coordinate, contiguous (L, K) planes
        gap = np.maximum(lo[k][None, :] - pts[k], pts[k] - hi[k][None, :])
        np.maximum(gap, 0.0, out=gap)
        total += gap * gap
    return np.sqrt(total, out=total)


def chamfer_lower_bound(a: np.ndarray, rows: np.ndarray, b: np.ndarray, lb: np.ndarray,
                        a_box: tuple | None = None, b_box: tuple | None = None) -> np.ndarray:
    """Lower bound of the Chamfer distance of K pairs, at O(L + M) per pair instead of O(L * M).

    Every point's nearest-point distance is at least its distance to the other polyline's
    bounding box, so the means of those distances bound the two Chamfer means from below.

    Args:
        a: (D, L, K) coordinate-major first polylines (see `coord_major`); rows: (K,) points of
            each that count in its mean.
        b: (D, M, K) second polylines; lb: (K,) their lengths.
        a_box, b_box: optional precomputed ``(lo, hi)`` box corners, each (D, K).

    Returns:
        float64 (K,).
    """
    a_box = a_box or (a.min(axis=1), a.max(axis=1))
    b_box = b_box or (b.min(axis=1), b.max(axis=1))
    da = _points_to_boxes(a, *b_box)
    db = _points_to_boxes(b, *a_box)
    da[np.arange(a.shape[1])[:, None] >= rows[None, :]] = 0.0
    db[np.arange(b.shape[1])[:, None] >= lb[None, :]] = 0.0
    return (da.sum(axis=0) / rows + db.sum(axis=0) / lb) / 2


def _chamfer_rows(a: np.ndarray, la: np.ndarray) -> np.ndarray:
    return la - (closed_ring(a, la) & (la > 1))


def _candidates(a, la, b, lb, relax, threshold):
    lower = box_lower_bound(a, la, b, lb) * relax[:, None]
    return np.nonzero(lower < threshold * (1 + MARGIN) + MARGIN)


def centerline_matrix(gts: list, preds: list, threshold: float = 3.0) -> np.ndarray:
    """Relaxed Fréchet matrix exactly as the devkit builds it (1024 where masked).

    Args:
        gts: G GT centerlines (n, 3).
        preds: P predicted centerlines (m, 3).
        threshold: Chamfer mask threshold (the largest Fréchet threshold, 3 m).

    Returns:
        float64 (G, P).
    """
    out = np.full((len(gts), len(preds)), MASKED)
    if len(gts) == 0 or len(preds) == 0:
        return out
    relax = relaxation_factors(gts)
    a, la = pack_polylines(gts)
    b, lb = pack_polylines(preds)
    rows = _chamfer_rows(a, la)
    gi, pj = _candidates(a, la, b, lb, relax, threshold)
    a, b = coord_major(a), coord_major(b)
    lo_a, hi_a, lo_b, hi_b = a.min(axis=1), a.max(axis=1), b.min(axis=1), b.max(axis=1)
    for s in range(0, len(gi), CHUNK_PAIRS):
        sg, sp = gi[s:s + CHUNK_PAIRS], pj[s:s + CHUNK_PAIRS]
        ag, bp = a[:, :, sg], b[:, :, sp]
        lower = chamfer_lower_bound(ag, rows[sg], bp, lb[sp], (lo_a[:, sg], hi_a[:, sg]), (lo_b[:, sp], hi_b[:, sp]))
        near = lower * relax[sg] < threshold * (1 + MARGIN) + MARGIN
        sg, sp, ag, bp = sg[near], sp[near], ag[:, :, near], bp[:, :, near]
        d = point_distances(ag, bp)
        keep = chamfer_from_distances(d, rows[sg], lb[sp]) * relax[sg] < threshold
        sg, sp = sg[keep], sp[keep]
        out[sg, sp] = frechet_from_distances(d[:, :, keep]) * relax[sg]
    return out


def lane_segment_matrix(gts: list, preds: list, threshold: float = 3.0) -> np.ndarray:
    """Relaxed lane-segment distance matrix as the devkit builds it (lossy mask kept).

    Args:
        gts: G dicts with 'centerline', 'left_laneline', 'right_laneline' (n, 3).
        preds: P dicts with the same keys.
        threshold: mask threshold on the relaxed centerline Chamfer distance.

    Returns:
        float64 (G, P): 0.5 * (Fréchet(center) + Chamfer(left) + Chamfer(right)) * relax,
        1024 where the centerline Chamfer mask fails.
    """
    out = np.full((len(gts), len(preds)), MASKED)
    if len(gts) == 0 or len(preds) == 0:
        return out
    relax = relaxation_factors([g['centerline'] for g in gts])
    a, la = pack_polylines([g['centerline'] for g in gts])
    b, lb = pack_polylines([p['centerline'] for p in preds])
    sides = []
    for key in ('left_laneline', 'right_laneline'):
        sa, sla = pack_polylines([g[key] for g in gts])
        sb, slb = pack_polylines([p[key] for p in preds])
        sides.append((coord_major(sa), _chamfer_rows(sa, sla), coord_major(sb), slb))
    rows = _chamfer_rows(a, la)
    gi, pj = _candidates(a, la, b, lb, relax, threshold)
    a, b = coord_major(a), coord_major(b)
    for s in range(0, len(gi), CHUNK_PAIRS):
        sg, sp = gi[s:s + CHUNK_PAIRS], pj[s:s + CHUNK_PAIRS]
        d = point_distances(a[:, :, sg], b[:, :, sp])
        keep = chamfer_from_distances(d, rows[sg], lb[sp]) * relax[sg] < threshold
        sg, sp = sg[keep], sp[keep]
        frechet = frechet_from_distances(d[:, :, keep])
        side_c = [
            chamfer_from_distances(point_distances(sa[:, :, sg], sb[:, :, sp]), srows[sg], slb[sp])
            for sa, srows, sb, slb in sides
        ]
        out[sg, sp] = 0.5 * (frechet + side_c[0] + side_c[1]) * relax[sg]
    return out


def chamfer_matrix(gts: list, preds: list, cutoff: float) -> np.ndarray:
    """Unrelaxed Chamfer matrix (areas), computed only where it can be below `cutoff`.

    Pairs whose box lower bound is >= cutoff get +inf instead of their true
    distance. Matching is unchanged: such a pair can be neither a match nor the
    nearest GT of a prediction that has a match (its distance exceeds the match).

    Args:
        gts: G polylines (n, D).
        preds: P polylines (m, D).
        cutoff: largest distance threshold that will be used.

    Returns:
        float64 (G, P).
    """
    out = np.full((len(gts), len(preds)), np.inf)
    if len(gts) == 0 or len(preds) == 0:
        return out
    a, la = pack_polylines(gts)
    b, lb = pack_polylines(preds)
    rows = _chamfer_rows(a, la)
    gi, pj = _candidates(a, la, b, lb, np.ones(len(gts)), cutoff)
    a, b = coord_major(a), coord_major(b)
    for s in range(0, len(gi), CHUNK_PAIRS):
        sg, sp = gi[s:s + CHUNK_PAIRS], pj[s:s + CHUNK_PAIRS]
        out[sg, sp] = chamfer_from_distances(point_distances(a[:, :, sg], b[:, :, sp]), rows[sg], lb[sp])
    return out

"""Vectorized polyline distances: discrete Fréchet, Chamfer, box IoU distance.

All functions work on a batch of K (GT, prediction) pairs at once; there is no
per-pair Python loop. Pairs sit on the last axis, (L, M, K), so every DP step and every reduction
works on contiguous vectors. Polylines of different lengths are packed by repeating
their last point, which leaves the discrete Fréchet distance unchanged
(duplicating a vertex in place does not change any coupling's cost) and leaves
nearest-point distances unchanged; Chamfer means use the true lengths.
"""

from __future__ import annotations

import numpy as np

CHUNK_PAIRS = 4096


def pack_polylines(lines: list) -> tuple[np.ndarray, np.ndarray]:
    """Pack polylines into one padded array.

    Args:
        lines: N arrays of shape (n_i, D), n_i >= 1, all with the same D.

    Returns:
        (packed, lengths): packed float64 (N, L, D) with L = max n_i, each line
        padded by repeating its last point; lengths int64 (N,).

    Shape:
        N may be 0, giving (0, 1, D) when D is known from no line: D defaults to 3.
    """
    if len(lines) == 0:
        return np.zeros((0, 1, 3)), np.zeros(0, dtype=np.int64)
    arrs = [np.asarray(x, dtype=np.float64) for x in lines]
    dims = {a.shape[1] if a.ndim == 2 else -1 for a in arrs}
    if len(dims) != 1 or -1 in dims or any(a.shape[0] < 1 for a in arrs):
        raise ValueError(f'polylines must be (n>=1, D) with one D, got shapes {[a.shape for a in arrs]}')
    lengths = np.array([a.shape[0] for a in arrs], dtype=np.int64)
    length = int(lengths.max())
    packed = np.empty((len(arrs), length, arrs[0].shape[1]))
    for i, a in enumerate(arrs):
        packed[i, : a.shape[0]] = a
        packed[i, a.shape[0]:] = a[-1]
    return packed, lengths


def closed_ring(packed: np.ndarray, lengths: np.ndarray) -> np.ndarray:
    """Which polylines end on their first point (the devkit then drops the last GT point).

    Args:
        packed: (N, L, D) from `pack_polylines`.
        lengths: (N,).

    Returns:
        bool (N,).
    """
    last = packed[np.arange(len(lengths)), lengths - 1]
    return np.all(packed[:, 0] == last, axis=-1)


def coord_major(packed: np.ndarray) -> np.ndarray:
    """Coordinate-major copy of packed polylines, so that gathered pairs are contiguous.

    Args:
        packed: (N, L, D).

    Returns:
        float64 (D, L, N).
    """
    return np.ascontiguousarray(packed.transpose(2, 1, 0))


def point_distances(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Euclidean distances between all points of K paired polylines, pairs on the last axis.

    Args:
        a: (D, L, K) first polylines (coordinate-major, see `coord_major`).
        b: (D, M, K) second polylines.

    Returns:
        float64 (L, M, K), entry [i, j, k] = ||a[:, i, k] - b[:, j, k]||.
    """
    if a.ndim != 3 or b.ndim != 3 or a.shape[0] != b.shape[0] or a.shape[2] != b.shape[2]:
        raise ValueError(f'expected (D, L, K) and (D, M, K), got {a.shape} and {b.shape}')
    out = np.zeros((a.shape[1], b.shape[1], a.shape[2]))
    tmp = np.empty_like(out)
    for k in range(a.shape[0]):  # per coordinate: no (L, M, K, D) temporary
        np.subtract(a[k][:, None, :], b[k][None, :, :], out=tmp)
        np.multiply(tmp, tmp, out=tmp)
        out += tmp
    return np.sqrt(out, out=out)


def chamfer_from_distances(d: np.ndarray, a_rows: np.ndarray, b_cols: np.ndarray) -> np.ndarray:
    """Symmetric Chamfer distance: mean of the two mean nearest-point distances.

    Args:
        d: (L, M, K) point distances from `point_distances` on padded polylines.
        a_rows: int (K,), how many leading points of the first polyline count in its mean
            (its length, or length - 1 for a closed GT ring).
        b_cols: int (K,), the same for the second polyline.

    Returns:
        float64 (K,).
    """
    big_l, big_m, _ = d.shape
    # A padded point repeats a real one, and a dropped closing GT point equals the
    # first one, so minima over all rows/columns are exact; only the means need counts.
    a_near = d.min(axis=1)
    b_near = d.min(axis=0)
    a_near[np.arange(big_l)[:, None] >= a_rows[None, :]] = 0.0
    b_near[np.arange(big_m)[:, None] >= b_cols[None, :]] = 0.0
    return (b_near.sum(axis=0) / b_cols + a_near.sum(axis=0) / a_rows) / 2


def frechet_from_distances(d: np.ndarray) -> np.ndarray:
    """Discrete Fréchet distance by dynamic programming vectorized over pairs.

    Args:
        d: (L, M, K) point distances of padded polylines (padding repeats the last point).

    Returns:
        float64 (K,).

    Notes:
        ca[i, j] = max(d[i, j], min(ca[i-1, j], ca[i-1, j-1], ca[i, j-1])) is
        evaluated as min(max(d, min(ca[i-1, j], ca[i-1, j-1])), max(d, ca[i, j-1])):
        the first term for a whole row at once, the second along the row.
    """
    big_l, big_m, k = d.shape
    if k == 0:
        return np.zeros(0)
    prev = np.maximum.accumulate(d[0], axis=0)
    shifted = np.empty_like(prev)
    row = np.empty_like(prev)
    tmp = np.empty(k)
    for i in range(1, big_l):
        shifted[0] = np.inf
        shifted[1:] = prev[:-1]
        np.minimum(prev, shifted, out=row)
        np.maximum(row, d[i], out=row)
        for j in range(1, big_m):
            np.maximum(d[i, j], row[j - 1], out=tmp)
            np.minimum(row[j], tmp, out=row[j])
        prev, row = row, prev
    return prev[big_m - 1].copy()


def _pairs(num_a: int, num_b: int) -> tuple[np.ndarray, np.ndarray]:
    ia, ib = np.meshgrid(np.arange(num_a), np.arange(num_b), indexing='ij')
    return ia.ravel(), ib.ravel()


def pairwise_frechet(gts: list, preds: list) -> np.ndarray:
    """Discrete Fréchet distance between every GT and every prediction (no relaxation, no filter).

    Args:
        gts: G polylines (n_i, D).
        preds: P polylines (m_j, D).

    Returns:
        float64 (G, P).
    """
    out = np.zeros((len(gts), len(preds)))
    if len(gts) == 0 or len(preds) == 0:
        return out
    a = coord_major(pack_polylines(gts)[0])
    b = coord_major(pack_polylines(preds)[0])
    ia, ib = _pairs(len(gts), len(preds))
    for s in range(0, len(ia), CHUNK_PAIRS):
        sa, sb = ia[s:s + CHUNK_PAIRS], ib[s:s + CHUNK_PAIRS]
        out[sa, sb] = frechet_from_distances(point_distances(a[:, :, sa], b[:, :, sb]))
    return out


def pairwise_chamfer(gts: list, preds: list, drop_closing_gt_point: bool = True) -> np.ndarray:
    """Chamfer distance between every GT and every prediction, the devkit's way.

    Args:
        gts: G polylines (n_i, D).
        preds: P polylines (m_j, D).
        drop_closing_gt_point: drop a GT's last point when it equals its first (devkit rule).

    Returns:
        float64 (G, P).
    """
    out = np.zeros((len(gts), len(preds)))
    if len(gts) == 0 or len(preds) == 0:
        return out
    a, la = pack_polylines(gts)
    b, lb = pack_polylines(preds)
    rows = la - (closed_ring(a, la) & (la > 1)) if drop_closing_gt_point else la
    a, b = coord_major(a), coord_major(b)
    ia, ib = _pairs(len(gts), len(preds))
    for s in range(0, len(ia), CHUNK_PAIRS):
        sa, sb = ia[s:s + CHUNK_PAIRS], ib[s:s + CHUNK_PAIRS]
        out[sa, sb] = chamfer_from_distances(point_distances(a[:, :, sa], b[:, :, sb]), rows[sa], lb[sb])
    return out


def _rounded(values: np.ndarray, wide: np.ndarray) -> np.ndarray:
    """Round to float32 where `wide` is False (float64 elsewhere), in place."""
    narrow = ~wide
    if narrow.any():
        values[narrow] = values[narrow].astype(np.float32)
    return values


def _picked(pred: np.ndarray, gt: np.ndarray, pred_wide, gt_wide, take_gt: np.ndarray):
    return np.where(take_gt, gt, pred), np.where(take_gt, gt_wide, pred_wide)


def iou_distance_matrix(gt_boxes: np.ndarray, pred_boxes: np.ndarray,
                        gt_float32=None, pred_float32=None) -> np.ndarray:
    """1 - IoU between axis-aligned boxes [[x1, y1], [x2, y2]], in the devkit's arithmetic.

    The devkit computes one pair at a time on numpy scalars of the boxes' own dtype
    (numpy 1.23 scalar promotion): `max`/`min` pick one corner (the prediction's on
    ties), every difference, product, sum and the ratio is float32 when both operands
    are float32 and float64 otherwise, and the final `1 - ratio` is float64. With
    float32 boxes (the collected GT, most models' output) the ratio is float32 so an
    IoU within a float32 rounding of 0.25 matches or not as it does in the devkit.
    Here every step is computed in float64 and rounded to float32 where the devkit's
    step is float32 (exact: float64 has more than 2 * 24 + 2 bits, so the double
    rounding of +, -, *, / is innocuous).

    Args:
        gt_boxes: (G, 2, 2).
        pred_boxes: (P, 2, 2).
        gt_float32: bool (G,), whether each GT box was a float32 array; None: all float64.
        pred_float32: bool (P,), the same for the predictions.

    Returns:
        float64 (G, P).
    """
    g = np.asarray(gt_boxes, dtype=np.float64).reshape(-1, 2, 2)
    p = np.asarray(pred_boxes, dtype=np.float64).reshape(-1, 2, 2)
    g_wide = np.ones(len(g), bool) if gt_float32 is None else ~np.asarray(gt_float32, bool).reshape(len(g))
    p_wide = np.ones(len(p), bool) if pred_float32 is None else ~np.asarray(pred_float32, bool).reshape(len(p))
    gw, pw = g_wide[:, None], p_wide[None, :]
    shape = (len(g), len(p))

    def corner(i, j, larger):
        a, b = p[None, :, i, j], g[:, None, i, j]
        v, w = _picked(a, b, pw, gw, b > a if larger else b < a)  # Python max/min keep the first on ties
        return np.broadcast_to(v, shape), np.broadcast_to(w, shape)

    x1, wx1 = corner(0, 0, True)
    y1, wy1 = corner(0, 1, True)
    x2, wx2 = corner(1, 0, False)
    y2, wy2 = corner(1, 1, False)
    dx, wdx = _rounded(x2 - x1, wx2 | wx1), wx2 | wx1
    dy, wdy = _rounded(y2 - y1, wy2 | wy1), wy2 | wy1
    # max(d, 0) gives the int 0 for a negative d; the product is then 0 whatever its type
    w_inter = wdx | wdy
    inter = _rounded(np.maximum(dx, 0) * np.maximum(dy, 0), w_inter)

    def area(b, wide):
        w = _rounded(b[:, 1, 0] - b[:, 0, 0], wide)
        h = _rounded(b[:, 1, 1] - b[:, 0, 1], wide)
        return _rounded(w * h, wide)

    w_sum = gw | pw
    union = _rounded(np.broadcast_to(area(p, p_wide)[None, :] + area(g, g_wide)[:, None], shape).copy(),
                     np.broadcast_to(w_sum, shape))
    w_union = w_sum | w_inter
    union = _rounded(union - inter, w_union)
    with np.errstate(divide='ignore', invalid='ignore'):
        ratio = _rounded(inter / union, w_union | w_inter)
    return 1 - ratio

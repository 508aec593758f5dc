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


def iou_distance_matrix(gt_boxes: np.ndarray, pred_boxes: np.ndarray) -> np.ndarray:
    """1 - IoU between axis-aligned boxes [[x1, y1], [x2, y2]].

    Args:
        gt_boxes: (G, 2, 2).
        pred_boxes: (P, 2, 2).

    Returns:
        float64 (G, P).
    """
    g = np.asarray(gt_boxes, dtype=np.float64).reshape(-1, 2, 2)
    p = np.asarray(pred_boxes, dtype=np.float64).reshape(-1, 2, 2)
    x1 = np.maximum(p[None, :, 0, 0], g[:, None, 0, 0])
    y1 = np.maximum(p[None, :, 0, 1], g[:, None, 0, 1])
    x2 = np.minimum(p[None, :, 1, 0], g[:, None, 1, 0])
    y2 = np.minimum(p[None, :, 1, 1], g[:, None, 1, 1])
    inter = np.maximum(x2 - x1, 0) * np.maximum(y2 - y1, 0)
    area_p = (p[:, 1, 0] - p[:, 0, 0]) * (p[:, 1, 1] - p[:, 0, 1])
    area_g = (g[:, 1, 0] - g[:, 0, 0]) * (g[:, 1, 1] - g[:, 0, 1])
    union = area_p[None, :] + area_g[:, None] - inter
    with np.errstate(divide='ignore', invalid='ignore'):
        return 1 - inter / union

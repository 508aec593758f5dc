"""Topology metric, v2.1 form (after devkit PR #77): mean of per-vertex APs.

For one frame and one matching, the predicted adjacency is moved into GT index
space; entries that involve an unmatched GT vertex become
`(1 - gt) * (0.5 + eps32)`. Then every GT vertex gets an AP for its outgoing
edges (rows) and one for its incoming edges (columns): predictions > 0.5 ranked
by confidence, AP = sum of precision at each hit / number of GT neighbours; no
neighbours and no predictions scores 1, otherwise an empty side scores 0.
"""

from __future__ import annotations

import numpy as np

THRESHOLD = 0.5
FILL = 0.5 + float(np.finfo(np.float32).eps)
EPS32 = np.finfo(np.float32).eps
#: matrix entries stacked into one `vertex_aps` call at most (about 1.6 MB per float64 temporary)
STACK_ENTRIES = 200_000


def matched_adjacency(gt: np.ndarray, pred: np.ndarray, rows: np.ndarray, cols: np.ndarray) -> np.ndarray:
    """Predicted adjacency in GT index space.

    Args:
        gt: (G, H) GT adjacency (0/1).
        pred: (P, Q) predicted adjacency (confidences).
        rows: int (P,), GT row matched by each predicted row, -1 if none.
        cols: int (Q,), GT column matched by each predicted column, -1 if none.

    Returns:
        float64 (G, H).
    """
    pred = np.asarray(pred, dtype=np.float64)
    if pred.shape != (len(rows), len(cols)):
        raise ValueError(f'pred adjacency {pred.shape} does not fit {len(rows)} x {len(cols)} matches')
    out = (1 - gt.astype(np.float64)) * FILL
    pr, pc = np.nonzero(rows >= 0)[0], np.nonzero(cols >= 0)[0]
    out[np.ix_(rows[pr], cols[pc])] = pred[np.ix_(pr, pc)]
    return out


def _vertex_ap_exact(gt_row: np.ndarray, pred_row: np.ndarray) -> float:
    """One vertex AP exactly as the devkit ranks it (used for rows with mixed ties)."""
    indices = np.arange(len(pred_row))
    keep = pred_row > THRESHOLD
    conf, cand = pred_row[keep], indices[keep]
    hits = np.isin(cand[np.argsort(-conf)], indices[gt_row.astype(bool)]).astype(np.float32)
    precision = np.cumsum(hits, dtype=np.float32) / np.maximum(
        np.arange(1, len(hits) + 1, dtype=np.float32), EPS32)
    return float(np.dot(precision.astype(np.float64), hits)) / int(gt_row.astype(bool).sum())


def vertex_aps(gt: np.ndarray, pred: np.ndarray) -> np.ndarray:
    """AP of every row of an adjacency matrix.

    Args:
        gt: (R, C) 0/1 GT adjacency.
        pred: (R, C) float predicted adjacency in GT index space.

    Returns:
        float64 (R,).
    """
    if gt.shape != pred.shape:
        raise ValueError(f'gt {gt.shape} and pred {pred.shape} differ')
    truth = gt.astype(bool)
    valid = pred > THRESHOLD
    num_gt = truth.sum(axis=1)
    num_pred = valid.sum(axis=1)
    key = np.where(valid, -pred, np.inf)
    order = np.argsort(key, axis=1, kind='stable')
    rel = np.take_along_axis(truth & valid, order, axis=1)
    ranked_valid = np.take_along_axis(valid, order, axis=1)
    precision = np.cumsum(rel, axis=1, dtype=np.float32) / np.maximum(
        np.arange(1, gt.shape[1] + 1, dtype=np.float32), EPS32)
    with np.errstate(divide='ignore', invalid='ignore'):
        ap = np.where(rel & ranked_valid, precision.astype(np.float64), 0.0).sum(axis=1) / num_gt
    ap = np.where((num_gt == 0) | (num_pred == 0), np.where((num_gt == 0) & (num_pred == 0), 1.0, 0.0), ap)
    # Rows where equal confidences mix hits and misses depend on the sort's tie order:
    # redo those with the devkit's own (default-kind) argsort.
    sorted_key = np.take_along_axis(key, order, axis=1)
    tie = (sorted_key[:, 1:] == sorted_key[:, :-1]) & ranked_valid[:, 1:] & (rel[:, 1:] != rel[:, :-1])
    for r in np.nonzero(tie.any(axis=1) & (num_gt > 0))[0]:
        ap[r] = _vertex_ap_exact(gt[r], pred[r])
    return ap


def topology_score(items) -> float:
    """TOP: mean of all vertex APs over frames (and thresholds, when items repeat frames).

    Every frame contributes its rows (outgoing edges) and its columns (incoming edges). Rows are
    independent, so all matrices with the same number of columns are stacked and scored in one
    `vertex_aps` call instead of one call per frame, threshold and direction.

    Args:
        items: iterable of (gt (G, H), pred (P, Q), rows (P,), cols (Q,)); frames whose
            GT has a zero-sized dimension are skipped.

    Returns:
        float; 0.0 when no frame remains.
    """
    by_width: dict[int, tuple[list, list]] = {}
    aps = []

    def flush(width: int) -> None:
        gts, preds = by_width.pop(width)
        aps.append(vertex_aps(np.concatenate(gts), np.concatenate(preds)))

    for gt, pred, rows, cols in items:
        if 0 in gt.shape:
            continue
        matched = matched_adjacency(gt, pred, rows, cols)
        for g, p in ((gt, matched), (gt.T, matched.T)):
            gts, preds = by_width.setdefault(g.shape[1], ([], []))
            gts.append(g)
            preds.append(p)
            if len(gts) * g.shape[0] * g.shape[1] > STACK_ENTRIES:  # bound the stacked temporaries
                flush(g.shape[1])
    for width in list(by_width):
        flush(width)
    if not aps:
        return 0.0
    return float(np.concatenate(aps).mean())

"""Average precision from per-frame TP flags pooled over frames.

`pooled_pr` pools and sorts like the devkit (and MapTR): the per-frame
confidence lists are concatenated with `np.hstack` (so their dtypes promote the
same way) and ordered with the default-kind `np.argsort` of the negated scores.

`ap_11point` is the devkit's 11-point interpolated AP in the numpy 1.23
arithmetic the reference runs with: recall and precision are float32, the
recall thresholds `np.arange(0, 1.001, 0.1)` are compared in float32, and the
sum is accumulated in float32. `ap_area` is MapTR's area under the
monotonised PR curve, also stored in float32.
"""

from __future__ import annotations

import numpy as np

EPS32 = np.finfo(np.float32).eps
RECALL_POINTS = np.arange(0, 1 + 1e-3, 0.1).astype(np.float32)


def pooled_pr(tps: list, confidences: list, num_gts: int) -> tuple[np.ndarray, np.ndarray] | None:
    """Pool frames, sort by confidence and return the PR curve.

    Args:
        tps: per-frame float32 (P_f,) TP flags (every non-TP is a false positive).
        confidences: per-frame (P_f,) confidence arrays built with `np.asarray`.
        num_gts: total GT count over all frames.

    Returns:
        (recall, precision) float32 (N,), or None when there is neither GT nor prediction.
    """
    if len(tps) != len(confidences):
        raise ValueError(f'{len(tps)} TP arrays but {len(confidences)} confidence arrays')
    conf = np.hstack(confidences) if confidences else np.zeros(0)
    tp = np.hstack(tps).astype(np.float32) if tps else np.zeros(0, np.float32)
    if tp.shape != conf.shape:
        raise ValueError(f'TP shape {tp.shape} differs from confidence shape {conf.shape}')
    if len(tp) == 0 and num_gts == 0:
        return None
    tp = tp[np.argsort(-conf)]
    cum_tp = np.cumsum(tp, dtype=np.float32)
    cum_fp = np.cumsum(np.float32(1) - tp, dtype=np.float32)
    recall = cum_tp / np.float32(max(num_gts, EPS32))
    precision = cum_tp / np.maximum(cum_tp + cum_fp, EPS32)
    return recall.astype(np.float32), precision.astype(np.float32)


def ap_11point(curve) -> np.float32:
    """Devkit 11-point AP; no GT and no prediction gives 1.

    Args:
        curve: (recall, precision) from `pooled_pr`, or None.

    Returns:
        np.float32 AP.
    """
    if curve is None:
        return np.float32(1)
    recall, precision = curve
    if len(recall) == 0:
        return np.float32(0)
    best_after = np.maximum.accumulate(precision[::-1])[::-1]
    first = np.searchsorted(recall, RECALL_POINTS, side='left')
    ap = np.float32(0)
    for i in first:
        ap = np.float32(ap + (best_after[i] if i < len(recall) else np.float32(0)))
    return np.float32(ap / np.float32(11))


def ap_area(curve) -> np.float32:
    """MapTR 'area' AP: area under the precision envelope; no GT gives 0.

    Args:
        curve: (recall, precision) from `pooled_pr`, or None (no GT, no prediction).

    Returns:
        np.float32 AP.
    """
    if curve is None:
        return np.float32(0)
    recall, precision = curve
    mrec = np.concatenate([[np.float32(0)], recall, [np.float32(1)]]).astype(np.float32)
    mpre = np.concatenate([[np.float32(0)], precision, [np.float32(0)]]).astype(np.float32)
    mpre = np.maximum.accumulate(mpre[::-1])[::-1]
    step = np.nonzero(mrec[1:] != mrec[:-1])[0]
    return np.float32(np.sum((mrec[step + 1] - mrec[step]) * mpre[step + 1]))

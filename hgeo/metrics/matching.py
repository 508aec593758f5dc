"""Greedy nearest-GT matching of one frame, vectorized.

Each prediction, taken in descending confidence, is compared only with its
nearest GT (first index on ties). It is a true positive if that distance passes
the threshold and that GT is still free; otherwise it is a false positive, even
when another free GT would pass. The confidence order is
`np.argsort(-np.asarray(confidences))` with numpy's default (unstable
quicksort) kind, exactly the call the devkit and MapTR make, so ties resolve
the same way they do on the same numpy.
"""

from __future__ import annotations

import numpy as np


def confidence_order(confidences) -> np.ndarray:
    """Descending-confidence order, as the devkit computes it.

    Args:
        confidences: (P,) array built with `np.asarray` from the submission's values.

    Returns:
        int (P,) indices.
    """
    return np.argsort(-np.asarray(confidences))


def greedy_match(
    distances: np.ndarray, order: np.ndarray, thresholds, inclusive: bool = False
) -> tuple[np.ndarray, np.ndarray]:
    """True positives and matched GT of each prediction for several thresholds.

    Args:
        distances: (G, P) distance matrix.
        order: (P,) prediction indices in descending confidence.
        thresholds: T distance thresholds.
        inclusive: match when distance <= threshold (MapTR) instead of < (devkit).

    Returns:
        (tp, match): tp float32 (T, P) with 1 for true positives (every other prediction
        is a false positive); match int64 (T, P), the matched GT index or -1.
    """
    num_gts, num_preds = distances.shape
    if order.shape != (num_preds,):
        raise ValueError(f'order must be ({num_preds},), got {order.shape}')
    thresholds = list(thresholds)
    tp = np.zeros((len(thresholds), num_preds), dtype=np.float32)
    match = np.full((len(thresholds), num_preds), -1, dtype=np.int64)
    if num_gts == 0 or num_preds == 0:
        return tp, match
    nearest = distances.argmin(axis=0)[order]
    best = distances.min(axis=0)[order]
    for t, thr in enumerate(thresholds):
        passing = np.nonzero(best <= thr if inclusive else best < thr)[0]
        _, first = np.unique(nearest[passing], return_index=True)
        winners = order[passing[first]]
        tp[t, winners] = 1
        match[t, winners] = nearest[passing[first]]
    return tp, match

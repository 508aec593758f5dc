"""Detection AP over frames: greedy matching per frame, pooled PR curve, AP per threshold."""

from __future__ import annotations

import numpy as np

from .ap import ap_11point, pooled_pr
from .matching import confidence_order, greedy_match


def detection_ap(frames: list, thresholds, ap_fn=ap_11point, inclusive: bool = False):
    """AP at each threshold, pooled over frames.

    Args:
        frames: list of (distances (G, P), confidences (list of P values)).
        thresholds: T distance thresholds.
        ap_fn: `ap_11point` (devkit) or `ap_area` (MapTR).
        inclusive: match at distance <= threshold (MapTR) instead of <.

    Returns:
        (aps, matches): aps np.float32 (T,); matches per frame, int64 (T, P), matched GT or -1.
    """
    thresholds = list(thresholds)
    tps, confs, matches = [[] for _ in thresholds], [], []
    num_gts = 0
    for dist, conf in frames:
        conf = np.asarray(conf)
        if dist.shape[1] != conf.shape[0]:
            raise ValueError(f'distance matrix {dist.shape} does not fit {conf.shape[0]} confidences')
        tp, match = greedy_match(dist, confidence_order(conf), thresholds, inclusive=inclusive)
        for t in range(len(thresholds)):
            tps[t].append(tp[t])
        confs.append(conf)
        matches.append(match)
        num_gts += dist.shape[0]
    aps = np.array([ap_fn(pooled_pr(tps[t], confs, num_gts)) for t in range(len(thresholds))], dtype=np.float32)
    return aps, matches


def filtered(dist: np.ndarray, gt_keep: np.ndarray, pred_keep: np.ndarray, conf: list):
    """Restrict a frame to the GT and predictions of one class.

    Args:
        dist: (G, P) distances.
        gt_keep: bool (G,).
        pred_keep: bool (P,).
        conf: P confidence values.

    Returns:
        (distances (G', P'), confidences list of P').
    """
    return dist[gt_keep][:, pred_keep], [c for c, k in zip(conf, pred_keep) if k]

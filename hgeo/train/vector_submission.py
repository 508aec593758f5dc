"""Vector-map model outputs -> the ``vectors`` submission that ``hgeo.metrics.evaluate_vectormap`` scores.

Per frame, as MapTR and StreamMapNet decode: the Q highest of the Q x 3 (query, class) sigmoid
probabilities (those at or above `score_threshold`), each one element of that class with that
probability as confidence and the query's points, metres (ego); a closed class (a pedestrian-crossing
ring) repeats its first point last (`hgeo.data.vectors.closed_polyline`).
"""

from __future__ import annotations

import numpy as np
import torch

from hgeo.data.vectors import CLOSED_CLASSES, VECTOR_CLASSES, closed_polyline


@torch.no_grad()
def to_vector_submission(outputs: dict, batch, score_threshold: float = 0.0) -> dict:
    """Per-frame predictions `{token: {'predictions': {'vectors': [...]}}}` of one batch (module docstring)."""
    probs = outputs['vector_logits'].detach().float().sigmoid().cpu()
    points = outputs['vector_points'].detach().float().cpu().numpy()
    _, Q, C = probs.shape
    conf, flat = probs.flatten(1).topk(Q, dim=1)
    results = {}
    for b, token in enumerate(batch.tokens):
        vectors = []
        for c, i in zip(conf[b].tolist(), flat[b].tolist()):
            if c < score_threshold:
                continue
            q, k = divmod(i, C)
            name = VECTOR_CLASSES[k]
            pts = points[b, q].astype(np.float32)
            vectors.append({'category': name, 'confidence': float(c),
                            'points': closed_polyline(pts) if name in CLOSED_CLASSES else pts})
        results[tuple(token)] = {'predictions': {'vectors': vectors}}
    return results

"""Lane-segment model outputs -> the official lane-segment submission (`hgeo.metrics.evaluate_lanesegment`).

Per frame, every query (above `score_threshold`) becomes one instance of its most likely category
(`hgeo.models.config.SEGMENT_CATEGORIES`), with that category's sigmoid probability as confidence:

- a lane segment: `lane_segment` item with `centerline`, `left_laneline`, `right_laneline` (10, 3)
  metres (ego), `left_laneline_type` / `right_laneline_type` (argmax: 0 none, 1 solid, 2 dash),
  `is_intersection_or_connector` False (not predicted; not scored);
- a pedestrian crossing: `area` item of category 1 with the ring of its boundaries
  (`hgeo.data.segments.crossing_area`, 20 points).

`topology_lsls` holds the sigmoid probabilities between the kept lane segments; the model predicts
no traffic elements (`traffic_element` is empty, `topology_lste` has no columns). Ids are unique
within a frame: lane segments 0..n-1, areas n..n+k-1.
"""

from __future__ import annotations

import numpy as np
import torch

from hgeo.data.segments import CROSSING, crossing_area


@torch.no_grad()
def to_segment_submission(outputs: dict, batch, score_threshold: float = 0.0) -> dict:
    """Per-frame predictions `{token: {'predictions': {...}}}` of one batch (module docstring)."""
    probs = outputs['segment_logits'].detach().float().sigmoid().cpu()
    conf, cat = probs.max(-1)
    points = outputs['segment_points'].detach().float().cpu().numpy()
    left_t = outputs['left_type_logits'].argmax(-1).cpu()
    right_t = outputs['right_type_logits'].argmax(-1).cpu()
    topo = outputs['topology_lsls'].detach().float().sigmoid().cpu()
    results = {}
    for b, token in enumerate(batch.tokens):
        kept = conf[b] >= score_threshold
        ls = torch.nonzero(kept & (cat[b] == 0)).flatten().tolist()
        ped = torch.nonzero(kept & (cat[b] == 1)).flatten().tolist()
        segments = [{
            'id': i, 'centerline': points[b, q, 0].astype(np.float32),
            'left_laneline': points[b, q, 1].astype(np.float32), 'right_laneline': points[b, q, 2].astype(np.float32),
            'left_laneline_type': int(left_t[b, q]), 'right_laneline_type': int(right_t[b, q]),
            'is_intersection_or_connector': False, 'confidence': float(conf[b, q])} for i, q in enumerate(ls)]
        areas = [{'id': len(ls) + j, 'category': CROSSING, 'points': crossing_area(points[b, q, 1], points[b, q, 2]),
                  'confidence': float(conf[b, q])} for j, q in enumerate(ped)]
        results[tuple(token)] = {'predictions': {
            'lane_segment': segments,
            'area': areas,
            'traffic_element': [],
            'topology_lsls': topo[b][ls][:, ls].numpy().astype(np.float32),
            'topology_lste': np.zeros((len(ls), 0), np.float32),
        }}
    return results

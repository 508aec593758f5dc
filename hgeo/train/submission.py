"""Model outputs -> the official OpenLane-V2 centerline submission format (`hgeo.metrics` scores it)."""

from __future__ import annotations

import numpy as np
import torch

NUM_ATTRIBUTES = 13


def _image_wh(batch, b: int) -> tuple[float, float]:
    """(W0, H0) of sample b's original CAM_FRONT image: `batch.image_hw`, else 2*cx, 2*cy of K."""
    hw = getattr(batch, 'image_hw', None)
    if hw is not None:
        h, w = hw[b]
        return float(w), float(h)
    k = batch.intrinsics[b, 0]
    return float(2 * k[0, 2]), float(2 * k[1, 2])


def te_category(attribute: int) -> int:
    """OpenLane-V2 TE category: 1 traffic light (attributes 0..3), 2 road sign."""
    return 1 if attribute < 4 else 2


@torch.no_grad()
def to_submission(outputs: dict, batch, score_threshold: float = 0.0) -> dict:
    """Per-frame predictions `{token: {'predictions': {...}}}` for one batch.

    Lanes: `lane_centerline` items with `points` (11, 3) metres (ego) and `confidence` =
    `lane_scores` where the model gives them (`ModelConfig.lane_rescore`), else sigmoid(lane_logits).
    Traffic elements: `points` (2, 2) = [[x1, y1], [x2, y2]] pixels of the ORIGINAL CAM_FRONT image, `attribute` = argmax over the 13 attribute classes, `confidence` =
    its softmax probability (the no-object class excluded). Queries below `score_threshold` are
    dropped. Topology: sigmoid probabilities between the kept items. Ids are unique across lanes
    and traffic elements of a frame (lanes 0..n-1, TEs n..n+k-1).
    """
    lane_scores = outputs.get('lane_scores')
    lane_scores = (outputs['lane_logits'].sigmoid() if lane_scores is None else lane_scores).detach().float().cpu()
    lane_points = outputs['lane_points'].detach().float().cpu()
    te_probs = outputs['te_logits'].detach().float().softmax(-1)[..., :NUM_ATTRIBUTES].cpu()
    te_conf, te_attr = te_probs.max(-1)
    te_boxes = outputs['te_boxes'].detach().float().cpu()
    ll = outputs['topology_ll'].detach().float().sigmoid().cpu()
    lt = outputs['topology_lt'].detach().float().sigmoid().cpu()
    results = {}
    for b, token in enumerate(batch.tokens):
        keep_l = torch.nonzero(lane_scores[b] >= score_threshold).flatten()
        keep_t = torch.nonzero(te_conf[b] >= score_threshold).flatten()
        lanes = [{'id': i, 'points': lane_points[b, q].numpy().astype(np.float32),
                  'confidence': float(lane_scores[b, q])} for i, q in enumerate(keep_l.tolist())]
        w0, h0 = _image_wh(batch, b)
        n = len(lanes)
        tes = []
        for j, q in enumerate(keep_t.tolist()):
            cx, cy, w, h = te_boxes[b, q].tolist()
            box = np.array([[(cx - w / 2) * w0, (cy - h / 2) * h0],
                            [(cx + w / 2) * w0, (cy + h / 2) * h0]], dtype=np.float32)
            attr = int(te_attr[b, q])
            tes.append({'id': n + j, 'points': box, 'attribute': attr, 'category': te_category(attr),
                        'confidence': float(te_conf[b, q])})
        results[tuple(token)] = {'predictions': {
            'lane_centerline': lanes,
            'traffic_element': tes,
            'topology_lclc': ll[b][keep_l][:, keep_l].numpy().astype(np.float32),
            'topology_lcte': lt[b][keep_l][:, keep_t].numpy().astype(np.float32),
        }}
    return results


def submission(results: dict, method: str = 'hgeo') -> dict:
    """Wrap merged per-frame results as the submission dict."""
    return {'method': method, 'authors': [], 'e-mail': '', 'institution / company': '', 'country / region': '',
            'results': results}

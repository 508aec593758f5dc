"""The vector-map model's criterion: named unweighted losses; ``total_loss`` weighs them.

Loss keys (always all present), each normalised by the number of GT elements of the batch's frames
(clamped to >= 1):

- ``vm_cls``: sigmoid focal over every query and the three classes (one-hot on the matched GT's class,
  background elsewhere);
- ``vm_pts``: matched point L1 in normalised coordinates (the mean over the points of |du| + |dv| +
  |dw|), the smallest over the GT element's equivalent point orders (``hgeo.models.vector_matcher``);
- ``aux{k}_vm_*`` for the earlier layers, each with its own matching.

Every frame of a streaming clip is a frame of the batch (``VectorBatch``: B * T frames) and is matched
on its own.
"""

from __future__ import annotations

from typing import Any

import torch
from torch import nn

from .config import ModelConfig
from .coords import to_normalized
from .criterion import _float32, sigmoid_focal
from .vector_matcher import VectorMatcher, order_l1


def _field(batch: Any, name: str):
    return batch[name] if isinstance(batch, dict) else getattr(batch, name)


class VectorCriterion(nn.Module):
    """``VectorCriterion(matcher, cfg)(outputs, batch) -> dict[str, Tensor]`` of unweighted scalar losses
    (keys: ``hgeo.models.criterion.loss_names(cfg)``)."""

    def __init__(self, matcher: VectorMatcher, cfg: ModelConfig) -> None:
        super().__init__()
        self.matcher = matcher
        self.cfg = cfg

    def _layer(self, out: dict, batch: Any, n: torch.Tensor) -> dict[str, torch.Tensor]:
        cfg = self.cfg
        matches = self.matcher(out, batch)
        logits, points = out["vector_logits"], out["vector_points"]
        gt, labels, closed = _field(batch, "vectors"), _field(batch, "vector_labels"), _field(batch, "vector_closed")
        target = torch.zeros_like(logits)
        pts = logits.sum() * 0.0
        for b, (pi, gi) in enumerate(matches):
            if not pi.numel():
                continue
            pi, gi = pi.to(logits.device), gi.to(logits.device)
            target[b, pi, labels[b, gi]] = 1.0
            p = to_normalized(points[b, pi], cfg)[None]  # (1, M, P, 3)
            g = to_normalized(gt[b, gi], cfg)[None]
            d, _ = order_l1(p, g, closed[b, gi][None])  # (1, M, M)
            pts = pts + d[0].diagonal().sum()
        return {"vm_cls": sigmoid_focal(logits, target, cfg.focal_alpha, cfg.focal_gamma) / n, "vm_pts": pts / n}

    def forward(self, outputs: dict, batch: Any) -> dict[str, torch.Tensor]:
        outputs = _float32(outputs)
        n = _field(batch, "vector_valid").sum().clamp(min=1).to(outputs["vector_logits"].dtype)
        losses = self._layer(outputs, batch, n)
        for k, aux in enumerate(outputs.get("aux", [])):
            losses |= {f"aux{k}_{name}": v for name, v in self._layer(aux, batch, n).items()}
        return losses


__all__ = ["VectorCriterion"]

"""The lane-segment model's criterion: named unweighted losses; ``total_loss`` weighs them.

Loss keys (always all present, zero when a part is off), each normalised by the number of GT
segments of the batch (lane segments and pedestrian crossings, clamped to >= 1) unless stated:

- ``ls_category``: sigmoid focal over every query and both categories (one-hot on the matched GT's
  category, background elsewhere);
- ``ls_centerline``: matched L1 of the centerline (normalised coordinates, the mean over the points
  of |du| + |dv| + |dw|);
- ``ls_boundary``: the same for the left and right boundaries (their mean);
- ``ls_line_type``: cross-entropy of the left and right line types of the matched segments (their sum);
- ``ls_topology``: sigmoid focal of the similarity logits ``topology_lsls_sim`` over all query pairs,
  targets from the matched GT pairs, / #positive pairs;
- ``center``: GAD's L_c, matched L1 between P_c and the GT centerline's centre (the mean of its two
  middle points), normalised coordinates;
- ``gcl``: the group InfoNCE (``hgeo.models.criterion.group_contrastive``) with the centerlines as lanes;
- ``aux{k}_ls_*`` for the earlier layers, each with its own matching.
"""

from __future__ import annotations

from typing import Any

import torch
import torch.nn.functional as F
from torch import nn

from .config import ModelConfig
from .coords import to_normalized
from .criterion import _float32, group_contrastive, sigmoid_focal
from .segment_matcher import SegmentMatcher


def _field(batch: Any, name: str):
    return batch[name] if isinstance(batch, dict) else getattr(batch, name)


class SegmentCriterion(nn.Module):
    """``SegmentCriterion(matcher, cfg)(outputs, batch) -> dict[str, Tensor]`` of unweighted scalar
    losses (keys: ``hgeo.models.criterion.loss_names(cfg)``)."""

    def __init__(self, matcher: SegmentMatcher, cfg: ModelConfig) -> None:
        super().__init__()
        self.matcher = matcher
        self.cfg = cfg

    def _layer(self, out: dict, batch: Any, matches: list, n: torch.Tensor) -> dict[str, torch.Tensor]:
        cfg = self.cfg
        logits, points = out["segment_logits"], out["segment_points"]
        gt, labels = _field(batch, "segments"), _field(batch, "segment_labels")
        target = torch.zeros_like(logits)
        zero = logits.sum() * 0.0
        centre, boundary, types = zero, zero, zero
        for b, (pi, gi) in enumerate(matches):
            if not pi.numel():
                continue
            pi, gi = pi.to(logits.device), gi.to(logits.device)
            target[b, pi, labels[b, gi]] = 1.0
            d = (to_normalized(points[b, pi], cfg) - to_normalized(gt[b, gi], cfg)).abs().sum(-1).mean(-1)  # (M, 3)
            centre = centre + d[:, 0].sum()
            boundary = boundary + d[:, 1:].mean(1).sum()
            types = types + F.cross_entropy(out["left_type_logits"][b, pi], _field(batch, "left_types")[b, gi],
                                            reduction="sum")
            types = types + F.cross_entropy(out["right_type_logits"][b, pi], _field(batch, "right_types")[b, gi],
                                            reduction="sum")
        return {
            "ls_category": sigmoid_focal(logits, target, cfg.focal_alpha, cfg.focal_gamma) / n,
            "ls_centerline": centre / n,
            "ls_boundary": boundary / n,
            "ls_line_type": types / n,
            "ls_topology": self._topology(out["topology_lsls_sim"], batch, matches),
        }

    def _topology(self, sim: torch.Tensor, batch: Any, matches: list) -> torch.Tensor:
        gt = _field(batch, "topology_lsls")
        t = torch.zeros_like(sim)
        for b, (pi, gi) in enumerate(matches):
            if pi.numel():
                pi, gi = pi.to(sim.device), gi.to(sim.device)
                t[b][pi[:, None], pi[None, :]] = gt[b][gi[:, None], gi[None, :]].to(t.dtype)
        return sigmoid_focal(sim, t, self.cfg.focal_alpha, self.cfg.focal_gamma) / t.sum().clamp(min=1)

    def forward(self, outputs: dict, batch: Any) -> dict[str, torch.Tensor]:
        cfg = self.cfg
        outputs = _float32(outputs)
        gt, valid = _field(batch, "segments"), _field(batch, "segment_valid")
        zero = outputs["segment_logits"].sum() * 0.0
        n = valid.sum().clamp(min=1).to(zero.dtype)
        matches = self.matcher(outputs, batch)
        losses = self._layer(outputs, batch, matches, n)
        center = zero
        if cfg.gcl.gad and "center_points" in outputs:
            K = gt.shape[3]
            gc = gt[:, :, 0, K // 2 - 1: K // 2 + 1].mean(2)  # (B, N, 3) the centerline's centre
            for b, (pi, gi) in enumerate(matches):
                if pi.numel():
                    p = to_normalized(outputs["center_points"][b, pi.to(zero.device)], cfg)
                    center = center + (p - to_normalized(gc[b, gi.to(zero.device)], cfg)).abs().sum()
            center = center / n
        losses["center"] = center
        losses["gcl"] = zero
        if cfg.gcl.contrastive and "gcl_embed" in outputs:
            # a query's score for the grouping: its most likely category
            score = outputs["segment_logits"].max(-1).values
            losses["gcl"] = group_contrastive(outputs["gcl_embed"], score, outputs["segment_points"][:, :, 0],
                                              gt[:, :, 0], valid, matches, cfg)
        for k, aux in enumerate(outputs.get("aux", [])):
            am = self.matcher(aux, batch)
            losses |= {f"aux{k}_{name}": v for name, v in self._layer(aux, batch, am, n).items()}
        return losses


__all__ = ["SegmentCriterion"]

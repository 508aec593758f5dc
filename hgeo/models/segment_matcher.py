"""Hungarian matching of lane-segment predictions to the padded GT (scipy ``linear_sum_assignment``)."""

from __future__ import annotations

from typing import Any

import torch

from .config import ModelConfig
from .coords import to_normalized
from .matcher import Match, _assign_valid, focal_class_cost


def segment_l1(pred: torch.Tensor, gt: torch.Tensor) -> torch.Tensor:
    """Pairwise lane-segment L1 in normalised coordinates: the mean over the 3 x K points (centerline,
    left, right) of |du| + |dv| + |dw|.

    Shape:
        - pred: :math:`(B, Q, 3, K, 3)`; gt: :math:`(B, N, 3, K, 3)`; output :math:`(B, Q, N)`.
    """
    if pred.dim() != 5 or gt.dim() != 5 or pred.shape[2:] != gt.shape[2:]:
        raise ValueError(f"pred and gt must be (B, *, 3, K, 3) alike, got {tuple(pred.shape)}, {tuple(gt.shape)}")
    n = pred.shape[2] * pred.shape[3]
    return torch.cdist(pred.flatten(2), gt.flatten(2), p=1) / n


def _field(batch: Any, name: str):
    return batch[name] if isinstance(batch, dict) else getattr(batch, name)


class SegmentMatcher:
    """One-to-one matching of lane-segment queries to GT segments.

    ``match(logits (B, Q, 2), points (B, Q, 3, K, 3) metres, gt (B, N, 3, K, 3) metres, labels (B, N)
    int64, valid (B, N) bool)`` -> list of B ``(pred_idx (M,), gt_idx (M,))`` int64 CPU tensors, M =
    min(Q, #valid), gt_idx indexing the padded N axis. Cost = ``segment_cls * focal(logit of the GT's
    category) + segment_pts * segment_l1`` (``ModelConfig.matcher``). ``__call__(outputs, batch)`` on
    the final outputs. Empty GT gives empty index tensors; no gradients.
    """

    def __init__(self, cfg: ModelConfig) -> None:
        self.cfg = cfg

    @torch.no_grad()
    def match(self, logits, points, gt, labels, valid) -> list[Match]:
        c = self.cfg.matcher
        cls = focal_class_cost(logits, self.cfg.focal_alpha, self.cfg.focal_gamma)  # (B, Q, 2)
        cls = torch.gather(cls, 2, labels.clamp(min=0)[:, None, :].expand(-1, cls.shape[1], -1))  # (B, Q, N)
        l1 = segment_l1(to_normalized(points, self.cfg), to_normalized(gt, self.cfg))
        return _assign_valid(c.segment_cls * cls + c.segment_pts * l1, valid)

    @torch.no_grad()
    def __call__(self, outputs: dict, batch: Any) -> list[Match]:
        return self.match(outputs["segment_logits"], outputs["segment_points"], _field(batch, "segments"),
                          _field(batch, "segment_labels"), _field(batch, "segment_valid"))

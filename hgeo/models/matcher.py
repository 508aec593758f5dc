"""Hungarian matching (scipy ``linear_sum_assignment``), batched over the samples of a Batch."""

from __future__ import annotations

from typing import Any

import torch
from scipy.optimize import linear_sum_assignment

from .config import ModelConfig
from .coords import to_normalized
from .inputs import batch_field

Match = tuple[torch.Tensor, torch.Tensor]


def box_cxcywh_to_xyxy(b: torch.Tensor) -> torch.Tensor:
    cx, cy, w, h = b.unbind(-1)
    return torch.stack([cx - w / 2, cy - h / 2, cx + w / 2, cy + h / 2], -1)


def generalized_box_iou(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """Pairwise GIoU of xyxy boxes a (N, 4), b (M, 4) -> (N, M)."""
    area_a = (a[:, 2] - a[:, 0]).clamp(min=0) * (a[:, 3] - a[:, 1]).clamp(min=0)
    area_b = (b[:, 2] - b[:, 0]).clamp(min=0) * (b[:, 3] - b[:, 1]).clamp(min=0)
    lt = torch.max(a[:, None, :2], b[None, :, :2])
    rb = torch.min(a[:, None, 2:], b[None, :, 2:])
    inter = (rb - lt).clamp(min=0).prod(-1)
    union = area_a[:, None] + area_b[None] - inter
    iou = inter / union.clamp(min=1e-7)
    lt_c = torch.min(a[:, None, :2], b[None, :, :2])
    rb_c = torch.max(a[:, None, 2:], b[None, :, 2:])
    area_c = (rb_c - lt_c).clamp(min=0).prod(-1)
    return iou - (area_c - union) / area_c.clamp(min=1e-7)


def lane_point_l1(pred: torch.Tensor, gt: torch.Tensor) -> torch.Tensor:
    """Pairwise lane L1: pred (..., Q, K, 3), gt (..., N, K, 3) normalised -> (..., Q, N): mean over the K
    points of the summed |du| + |dv| + |dw|."""
    K = pred.shape[-2]
    return torch.cdist(pred.flatten(-2), gt.flatten(-2), p=1) / K


def focal_class_cost(logits: torch.Tensor, alpha: float, gamma: float) -> torch.Tensor:
    """Deformable-DETR focal cost of predicting "lane": logits (...) -> (...)."""
    p = logits.sigmoid()
    neg = (1 - alpha) * p.pow(gamma) * -(1 - p + 1e-8).log()
    pos = alpha * (1 - p).pow(gamma) * -(p + 1e-8).log()
    return pos - neg


def _empty() -> Match:
    return torch.zeros(0, dtype=torch.long), torch.zeros(0, dtype=torch.long)


def _assign_valid(cost: torch.Tensor, valid: torch.Tensor) -> list[Match]:
    """Per-sample Hungarian assignment over the valid GT columns of a batched cost.

    Args:
        cost: (B, Q, N) batched cost; valid: (B, N) bool GT mask.

    Returns:
        B pairs (pred_idx, gt_idx), gt_idx indexing the padded axis.
    """
    out = []
    for b in range(cost.shape[0]):
        cols = valid[b].nonzero().flatten().cpu()
        if cols.numel() == 0:
            out.append(_empty())
            continue
        r, c = _lsa(cost[b][:, cols.to(cost.device)])
        out.append((r, cols[c]))
    return out


def _lsa(cost: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    r, c = linear_sum_assignment(cost.detach().cpu().double().numpy())
    return torch.as_tensor(r, dtype=torch.long), torch.as_tensor(c, dtype=torch.long)


class HungarianMatcher:
    """One-to-one matching of predictions to padded ground truth.

    Shapes (B batch, Q lane queries, N padded GT lanes, K = 11 points, Qt TE queries, T padded GT TEs):

    - ``match_lanes(logits (B, Q), points (B, Q, K, 3) metres, gt (B, N, K, 3) metres, valid (B, N) bool)``
      -> list of B ``(pred_idx (M,), gt_idx (M,))`` int64 CPU tensors, M = min(Q, #valid), pred_idx
      ascending, gt_idx indexing the padded N axis. Cost = ``lane_cls * focal(logit) + lane_pts *
      L1`` (L1 in normalised BEV coordinates, see ``lane_point_l1``).
    - ``match_tes(logits (B, Qt, 14), boxes (B, Qt, 4), gt_boxes (B, T, 4), labels (B, T), valid (B, T))``
      -> list of B ``(pred_idx, gt_idx)``. Cost = ``-te_cls * softmax(logits)[label] + te_l1 * L1(cxcywh)
      - te_giou * GIoU``.
    - ``match_lane_single`` / ``match_te_single``: the same for one sample with unpadded GT
      (``gt (n, K, 3)``; ``gt_boxes (n, 4)``, ``labels (n,)``).
    - ``__call__(outputs, batch) -> {"lanes": [...], "tes": [...]}`` on the final outputs.
    Empty GT gives empty index tensors. Matching never carries gradients.
    """

    def __init__(self, cfg: ModelConfig) -> None:
        self.cfg = cfg
        self.costs = cfg.matcher

    # --- lanes ---
    def _lane_cost(self, logits: torch.Tensor, points: torch.Tensor, gt: torch.Tensor) -> torch.Tensor:
        c = self.costs
        cls = focal_class_cost(logits, self.cfg.focal_alpha, self.cfg.focal_gamma)[..., None]
        l1 = lane_point_l1(to_normalized(points, self.cfg), to_normalized(gt, self.cfg))
        return c.lane_cls * cls + c.lane_pts * l1

    @torch.no_grad()
    def match_lane_single(self, logits: torch.Tensor, points: torch.Tensor, gt: torch.Tensor) -> Match:
        if gt.shape[0] == 0:
            return _empty()
        return _lsa(self._lane_cost(logits, points, gt))

    @torch.no_grad()
    def match_lanes(self, logits, points, gt, valid) -> list[Match]:
        return _assign_valid(self._lane_cost(logits, points, gt), valid)  # one batched cost

    # --- traffic elements ---
    def _te_cost(self, logits, boxes, gt_boxes, labels) -> torch.Tensor:
        """logits (..., Qt, 14), boxes (..., Qt, 4), gt (..., T, 4), labels (..., T) -> (..., Qt, T)."""
        c = self.costs
        prob = logits.softmax(-1)
        idx = labels.clamp(min=0)[..., None, :].expand(*prob.shape[:-1], labels.shape[-1])
        cls = -torch.gather(prob, -1, idx)
        l1 = torch.cdist(boxes, gt_boxes, p=1)
        if boxes.dim() == 2:
            giou = generalized_box_iou(box_cxcywh_to_xyxy(boxes), box_cxcywh_to_xyxy(gt_boxes))
        else:
            giou = torch.stack([generalized_box_iou(box_cxcywh_to_xyxy(p), box_cxcywh_to_xyxy(g)) for p, g in zip(boxes, gt_boxes)])
        return c.te_cls * cls + c.te_l1 * l1 - c.te_giou * giou

    @torch.no_grad()
    def match_te_single(self, logits, boxes, gt_boxes, labels) -> Match:
        if gt_boxes.shape[0] == 0:
            return _empty()
        return _lsa(self._te_cost(logits, boxes, gt_boxes, labels))

    @torch.no_grad()
    def match_tes(self, logits, boxes, gt_boxes, labels, valid) -> list[Match]:
        if gt_boxes.shape[1] == 0:
            return [_empty() for _ in range(logits.shape[0])]
        return _assign_valid(self._te_cost(logits, boxes, gt_boxes, labels), valid)

    @torch.no_grad()
    def __call__(self, outputs: dict, batch: Any) -> dict[str, list[Match]]:
        return {
            "lanes": self.match_lanes(outputs["lane_logits"], outputs["lane_points"], batch_field(batch, "lanes"), batch_field(batch, "lane_valid")),
            "tes": self.match_tes(outputs["te_logits"], outputs["te_boxes"], batch_field(batch, "te_boxes"),
                                  batch_field(batch, "te_labels"), batch_field(batch, "te_valid")),
        }

"""Permutation-equivalent Hungarian matching of map-element predictions (MapTR, StreamMapNet).

A map element of P points has several equivalent point orders: an open polyline (divider, boundary)
its two directions, a closed ring (pedestrian crossing) its P start points in either direction (2P
orders). The point distance between a prediction and a GT element is the smallest over the GT's
equivalent orders, in the matching (scipy ``linear_sum_assignment``) and in the loss alike.
"""

from __future__ import annotations

from typing import Any

import torch

from .config import ModelConfig
from .coords import to_normalized
from .matcher import Match, _assign_valid, focal_class_cost


def order_indices(P: int, device=None) -> tuple[torch.Tensor, torch.Tensor]:
    """The point orders of an open and of a closed element of P points, each (2P, P) int64: closed,
    the P rotations then the P rotations of the reversed ring; open, forward and backward alternating
    (repeated, so that both have 2P rows)."""
    k = torch.arange(P, device=device)
    rolls = (k[None, :] + k[:, None]) % P
    closed = torch.cat([rolls, rolls.flip(1)])
    open_ = torch.stack([k, k.flip(0)]).repeat(P, 1)
    return open_, closed


def equivalent_orders(points: torch.Tensor, closed: torch.Tensor) -> torch.Tensor:
    """Every equivalent point order of each element (module docstring).

    Shape:
        - points: :math:`(B, N, P, D)`; closed: :math:`(B, N)` bool; output :math:`(B, N, 2P, P, D)`.
    """
    if points.dim() != 4 or closed.shape != points.shape[:2]:
        raise ValueError(f"points must be (B, N, P, D) and closed (B, N), got {tuple(points.shape)}, {tuple(closed.shape)}")
    B, N, P, D = points.shape
    open_, ring = order_indices(P, points.device)
    idx = torch.where(closed[:, :, None, None], ring, open_)  # (B, N, 2P, P)
    src = points[:, :, None].expand(B, N, 2 * P, P, D)
    return torch.gather(src, 3, idx[..., None].expand(B, N, 2 * P, P, D))


def order_l1(pred: torch.Tensor, gt: torch.Tensor, closed: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Pairwise point L1 (the mean over the P points of the summed coordinate differences), the smallest
    over each GT element's equivalent orders, and the order that gives it.

    Shape:
        - pred: :math:`(B, Q, P, D)`; gt: :math:`(B, N, P, D)`; closed: :math:`(B, N)`;
          output: distance :math:`(B, Q, N)` and order index :math:`(B, Q, N)` into ``equivalent_orders``.
    """
    if pred.dim() != 4 or gt.dim() != 4 or pred.shape[2:] != gt.shape[2:] or pred.shape[0] != gt.shape[0]:
        raise ValueError(f"pred and gt must be (B, *, P, D) alike, got {tuple(pred.shape)}, {tuple(gt.shape)}")
    B, Q, P, _ = pred.shape
    N = gt.shape[1]
    orders = equivalent_orders(gt, closed).flatten(3)  # (B, N, 2P, P * D)
    d = torch.cdist(pred.flatten(2), orders.flatten(1, 2), p=1).view(B, Q, N, 2 * P) / P
    return d.min(-1)


def _field(batch: Any, name: str):
    return batch[name] if isinstance(batch, dict) else getattr(batch, name)


class VectorMatcher:
    """One-to-one matching of map-element queries to GT elements.

    ``match(logits (B, Q, 3), points (B, Q, P, 3) metres, gt (B, N, P, 3) metres, labels (B, N) int64,
    closed (B, N) bool, valid (B, N) bool)`` -> list of B ``(pred_idx (M,), gt_idx (M,))`` int64 CPU
    tensors, M = min(Q, #valid), gt_idx indexing the padded N axis. Cost = ``vm_cls * focal(logit of the
    GT's class) + vm_pts * order_l1`` in normalised coordinates (``ModelConfig.matcher``).
    ``__call__(outputs, batch)`` on the outputs' ``vector_logits`` / ``vector_points``. Empty GT gives
    empty index tensors; no gradients.
    """

    def __init__(self, cfg: ModelConfig) -> None:
        self.cfg = cfg

    @torch.no_grad()
    def match(self, logits, points, gt, labels, closed, valid) -> list[Match]:
        c = self.cfg.matcher
        cls = focal_class_cost(logits, self.cfg.focal_alpha, self.cfg.focal_gamma)  # (B, Q, 3)
        cls = torch.gather(cls, 2, labels.clamp(min=0)[:, None, :].expand(-1, cls.shape[1], -1))  # (B, Q, N)
        l1, _ = order_l1(to_normalized(points, self.cfg), to_normalized(gt, self.cfg), closed)
        return _assign_valid(c.vm_cls * cls + c.vm_pts * l1, valid)

    @torch.no_grad()
    def __call__(self, outputs: dict, batch: Any) -> list[Match]:
        return self.match(outputs["vector_logits"], outputs["vector_points"], _field(batch, "vectors"),
                          _field(batch, "vector_labels"), _field(batch, "vector_closed"),
                          _field(batch, "vector_valid"))


__all__ = ["VectorMatcher", "equivalent_orders", "order_indices", "order_l1"]

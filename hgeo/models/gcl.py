"""GCL: geometry-aware decoding (GAD), GT grouping and the group InfoNCE term.

GAD (per decoder layer, normalised coordinates; additions in inverse-sigmoid space for the centre):
``P_c = sigmoid(CenRegHead(Q) + logit(P_r))`` (the centre, (B, Q, 3)), ``P_I = InsRegHead(Q) + P_c``
(the 11 points as offsets from the centre), and ``Q' = Q + Sinpos(P_c)`` is the query position of
the cross-attention. P_r is the previous layer's (detached) P_c, a learned reference at layer 1.

Grouping (from GT, metres): a lane is *curved* (group 0) when its total absolute turning angle
exceeds ``curvature_threshold`` (rad); straight lanes are split by 2-means on the doubled heading
angle (line orientation, direction-free) into G_l1 (group 1, the cluster whose orientation is closer
to the ego x axis) and G_l2 (group 2), unless the two centres are less than
``orientation_split_deg`` apart (then all straight lanes are group 1). Invalid lanes get -1.
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F
from torch import nn

from .config import GCLConfig
from .coords import inverse_sigmoid
from .mlp import mlp

CURVED, STRAIGHT_1, STRAIGHT_2 = 0, 1, 2


class GADHeads(nn.Module):
    """CenRegHead + InsRegHead of one decoder layer."""

    def __init__(self, dim: int, num_points: int) -> None:
        super().__init__()
        self.num_points = num_points
        self.cen = mlp(dim, dim, 3)
        self.ins = mlp(dim, dim, num_points * 3)
        nn.init.zeros_(self.cen[-1].weight)
        nn.init.zeros_(self.cen[-1].bias)

    def center(self, q: torch.Tensor, p_r: torch.Tensor) -> torch.Tensor:
        """q (B, Q, D), p_r (B, Q, 3) normalised -> P_c (B, Q, 3)."""
        return torch.sigmoid(self.cen(q) + inverse_sigmoid(p_r))

    def instance(self, q: torch.Tensor, p_c: torch.Tensor, shape: torch.Tensor | None = None) -> torch.Tensor:
        """-> P_I (B, Q, K, 3) = InsRegHead(q) + P_c (+ ``shape (B, Q, K, 3)``: the refining decoder's
        previous points relative to their mean, so the head predicts a residual of the last shape)."""
        B, Q, _ = q.shape
        p = self.ins(q).view(B, Q, self.num_points, 3) * 0.5 + p_c[:, :, None, :]
        return p if shape is None else p + shape


class ProjectionHead(nn.Module):
    """Query features (B, Q, D) -> L2-normalised z (B, Q, proj_dim)."""

    def __init__(self, dim: int, proj_dim: int) -> None:
        super().__init__()
        self.mlp = mlp(dim, dim, proj_dim)

    def forward(self, q: torch.Tensor) -> torch.Tensor:
        return F.normalize(self.mlp(q), dim=-1)


def turning_angle(lanes: torch.Tensor) -> torch.Tensor:
    """lanes (..., K, >=2) -> total absolute turning angle (...) in rad (zero-length segments ignored)."""
    seg = lanes[..., 1:, :2] - lanes[..., :-1, :2]
    length = seg.norm(dim=-1)
    ang = torch.atan2(seg[..., 1], seg[..., 0])
    d = ang[..., 1:] - ang[..., :-1]
    d = torch.atan2(torch.sin(d), torch.cos(d)).abs()
    ok = (length[..., 1:] > 1e-3) & (length[..., :-1] > 1e-3)
    return (d * ok).sum(-1)


def group_lanes(lanes: torch.Tensor, valid: torch.Tensor, cfg: GCLConfig) -> torch.Tensor:
    """lanes (N, K, 3) metres, valid (N,) bool -> groups (N,) int64 in {-1, 0 curved, 1 G_l1, 2 G_l2}."""
    N = lanes.shape[0]
    groups = torch.full((N,), -1, dtype=torch.long, device=lanes.device)
    if N == 0:
        return groups
    lanes = lanes.detach().double()
    curved = turning_angle(lanes) > cfg.curvature_threshold
    groups[valid & curved] = CURVED
    straight = (valid & ~curved).nonzero().flatten()
    if straight.numel() == 0:
        return groups
    chord = lanes[straight, -1, :2] - lanes[straight, 0, :2]
    theta2 = 2 * torch.atan2(chord[:, 1], chord[:, 0])
    pts = torch.stack([theta2.cos(), theta2.sin()], -1)  # (S, 2) on the unit circle
    labels = torch.zeros(len(straight), dtype=torch.long, device=lanes.device)
    if len(straight) >= 2:
        # deterministic init: the first lane and the one farthest from it
        c = torch.stack([pts[0], pts[(pts - pts[0]).norm(dim=-1).argmax()]])
        for _ in range(cfg.kmeans_iters):
            labels = torch.cdist(pts, c).argmin(1)
            for k in range(2):
                if (labels == k).any():
                    m = pts[labels == k].mean(0)
                    c[k] = m / m.norm().clamp(min=1e-9)
        labels = torch.cdist(pts, c).argmin(1)
        ang = torch.atan2(c[:, 1], c[:, 0])  # doubled orientation of the centres
        sep = torch.atan2(torch.sin(ang[0] - ang[1]), torch.cos(ang[0] - ang[1])).abs() / 2  # line-angle gap
        if (labels == 0).all() or (labels == 1).all() or sep < math.radians(cfg.orientation_split_deg):
            labels = torch.zeros_like(labels)
        elif ang[1].abs() < ang[0].abs():  # cluster closer to the ego x axis is G_l1
            labels = 1 - labels
    groups[straight] = STRAIGHT_1 + labels
    return groups


def assign_by_geometry(lanes: torch.Tensor, gt_lanes: torch.Tensor, gt_groups: torch.Tensor,
                       cfg: GCLConfig) -> torch.Tensor:
    """Groups of lanes (predictions) from their own shape (``gcl.unmatched = "own_geometry"``).

    A lane is curved when its turning angle exceeds ``curvature_threshold``; a straight lane takes
    the straight GT group (G_l1 / G_l2) whose mean line orientation is nearest its own (-1 when the
    frame has no straight GT lane).

    Shape:
        - lanes: :math:`(Q, K, 3)` metres; gt_lanes: :math:`(N, K, 3)` metres; gt_groups: :math:`(N,)`.
        - Output: :math:`(Q,)` int64.
    """
    lanes, gt_lanes = lanes.detach().double(), gt_lanes.detach().double()

    def doubled(x):
        chord = x[:, -1, :2] - x[:, 0, :2]
        t = 2 * torch.atan2(chord[:, 1], chord[:, 0])
        return torch.stack([t.cos(), t.sin()], -1)

    out = torch.full((lanes.shape[0],), -1, dtype=torch.long, device=lanes.device)
    curved = turning_angle(lanes) > cfg.curvature_threshold
    out[curved] = CURVED
    centres, ids = [], []
    for g in (STRAIGHT_1, STRAIGHT_2):
        m = gt_groups == g
        if m.any():
            c = doubled(gt_lanes[m]).mean(0)
            centres.append(c / c.norm().clamp(min=1e-9))
            ids.append(g)
    if centres and (~curved).any():
        d = torch.cdist(doubled(lanes[~curved]), torch.stack(centres))
        out[~curved] = torch.tensor(ids, device=lanes.device)[d.argmin(1)]
    return out


def info_nce(z: torch.Tensor, groups: torch.Tensor, scores: torch.Tensor, anchors: torch.Tensor,
             score_threshold: float, temperature: float = 1.0) -> tuple[torch.Tensor, int]:
    """The paper's group InfoNCE over one frame.

    z (Q, Dz) L2-normalised; groups (Q,) int64 group per query (-1: none); scores (Q,) in [0, 1];
    anchors (A,) int64 query indices (the queries matched to GT). For anchor v: positives
    P_v = {p != v : groups[p] == groups[v], scores[p] > t_s}, negatives N_v = {n : groups[n] not in
    {groups[v], -1}, scores[n] > t_s}, s_ij = z_i . z_j / temperature (temperature 1: the paper's
    equation has none), and, summed over the anchors (the equation's sum over v, with one positive
    term per anchor: the mean over the anchor's positives k+),
    ``L = -sum_v mean_{k+ in P_v} log( exp s_vk+ / (exp s_vk+ + sum_{k- in N_v} exp s_vk-) )``.
    An anchor contributes when it has at least one positive and one negative.
    Returns (L, number of contributing anchors).
    """
    if anchors.numel() == 0:
        return z.sum() * 0.0, 0
    sim = z[anchors] @ z.T / temperature  # (A, Q)
    ga = groups[anchors][:, None]
    ok = (scores > score_threshold)[None, :] & (groups[None, :] >= 0)
    not_self = torch.ones_like(sim, dtype=torch.bool)
    not_self[torch.arange(len(anchors)), anchors] = False
    pos = ok & (groups[None, :] == ga) & not_self
    neg = ok & (groups[None, :] != ga)
    has = pos.any(1) & neg.any(1) & (ga[:, 0] >= 0)
    if not has.any():
        return z.sum() * 0.0, 0
    neg_lse = torch.logsumexp(sim.masked_fill(~neg, torch.finfo(sim.dtype).min), 1, keepdim=True)  # (A, 1)
    term = torch.logaddexp(sim, neg_lse) - sim  # -log(e^s / (e^s + sum_neg e^s-)) for every (v, k) pair
    per_anchor = (term * pos).sum(1) / pos.sum(1).clamp(min=1)
    return per_anchor[has].sum(), int(has.sum())

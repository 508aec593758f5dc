"""Lane-lane (TopoLogic-style) and lane-traffic-element topology heads."""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn

from .coords import inverse_sigmoid


def _mlp(i: int, h: int, o: int) -> nn.Sequential:
    return nn.Sequential(nn.Linear(i, h), nn.ReLU(inplace=True), nn.Linear(h, o))


class PairMLP(nn.Module):
    """``MLP([a_i, b_j])`` for all pairs: (B, Q, D), (B, T, D) -> (B, Q, T) logits. The first linear layer
    on the concatenation is computed as ``W_a a_i + W_b b_j`` (identical, without the (Q, T, 2D) tensor)."""

    def __init__(self, dim: int) -> None:
        super().__init__()
        self.fa = nn.Linear(dim, dim)
        self.fb = nn.Linear(dim, dim, bias=False)
        self.out = nn.Linear(dim, 1)

    def forward(self, a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
        h = torch.relu(self.fa(a)[:, :, None, :] + self.fb(b)[:, None, :, :])
        return self.out(h).squeeze(-1)


class LaneTopology(nn.Module):
    """Lane-lane topology of one decoder layer.

    sim (B, Q, Q): similarity logits ``MLP([MLP_s(q_i), MLP_e(q_j)])`` (i -> j, i.e. lane j follows lane i).
    T_geo (B, Q, Q) = ``exp(-d^P / w)`` with d the L1 distance (normalised u, v) from the end point of
    lane i to the start point of lane j; P, w > 0 learnable (softplus). Fusion
    ``A = lambda1 * sigmoid(sim) + lambda2 * T_geo`` (lambda1, lambda2 > 0 learnable) is fed to the next
    decoder layer as a row-normalised graph convolution; the topology logit reported is
    ``logit(A / (lambda1 + lambda2))``.
    """

    def __init__(self, dim: int, propagates: bool = True) -> None:
        super().__init__()
        self.src = _mlp(dim, dim, dim)
        self.dst = _mlp(dim, dim, dim)
        self.pair = PairMLP(dim)
        self._p = nn.Parameter(torch.tensor(0.5413))  # softplus -> 1.0
        self._w = nn.Parameter(torch.tensor(-2.2522))  # softplus -> 0.1
        self._l1 = nn.Parameter(torch.tensor(0.5413))
        self._l2 = nn.Parameter(torch.tensor(0.5413))
        self.gcn = nn.Linear(dim, dim) if propagates else None  # the last layer feeds no next layer

    def geometric(self, points: torch.Tensor) -> torch.Tensor:
        """points (B, Q, K, >=2) normalised -> T_geo (B, Q, Q)."""
        end, start = points[:, :, -1, :2], points[:, :, 0, :2]
        d = (end[:, :, None, :] - start[:, None, :, :]).abs().sum(-1)
        P, w = F.softplus(self._p), F.softplus(self._w)
        return torch.exp(-(d + 1e-6).pow(P) / w)

    def forward(self, q: torch.Tensor, points: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """q (B, Q, D), points (B, Q, K, 3) normalised -> (logits (B, Q, Q), fused adjacency A (B, Q, Q))."""
        sim = self.pair(self.src(q), self.dst(q))
        l1, l2 = F.softplus(self._l1), F.softplus(self._l2)
        A = l1 * torch.sigmoid(sim) + l2 * self.geometric(points)
        return inverse_sigmoid(A / (l1 + l2)), A

    def propagate(self, q: torch.Tensor, A: torch.Tensor) -> torch.Tensor:
        """Graph convolution ``q + relu(W (A_norm q))`` with A row-normalised (successors and predecessors)."""
        A = A + A.transpose(1, 2)
        A = A / A.sum(-1, keepdim=True).clamp(min=1e-6)
        return q + F.relu(self.gcn(A @ q))


class LaneTETopology(nn.Module):
    """Lane-TE logits (B, Q, Qt) = MLP([MLP_l(lane_q), MLP_t(te_q)])."""

    def __init__(self, dim: int) -> None:
        super().__init__()
        self.lane = _mlp(dim, dim, dim)
        self.te = _mlp(dim, dim, dim)
        self.pair = PairMLP(dim)

    def forward(self, lane_q: torch.Tensor, te_q: torch.Tensor) -> torch.Tensor:
        return self.pair(self.lane(lane_q), self.te(te_q))

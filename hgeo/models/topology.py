"""Lane-lane and lane-traffic-element topology, as TopoLogic does it.

Per decoder layer l, ``LaneSimilarity`` gives the similarity logits ``sim (B, Q, Q)`` =
``MLP([MLP_s(q_i), MLP_e(q_j)])`` (i -> j: lane j follows lane i), **supervised at every layer**.
``TopologyFusion`` (one module, shared by the layers, so that the final prediction uses trained
values) computes the geometric topology on **detached** points in **metres**:
``d_ij = || end_i - start_j ||_2`` (x, y), ``T_geo = exp(-d^P / w) * (1 - I)`` (the diagonal masked),
with learnable P, w > 0 initialised at P = 2, w = 10, and the fused adjacency
``A = lambda1 * sigmoid(sim.detach()) + lambda2 * T_geo`` (lambda1, lambda2 > 0 learnable). A drives
the next layer's ``LaneGCN``; the reported ``topology_ll`` logit is ``logit(A / (lambda1 + lambda2))``
(the same fusion gives the final prediction). P, w and lambda learn through the GCN.

``LaneGCN``: separate forward (successor) and backward (predecessor) weights,
``q + relu(W_f (A_f q) + W_b (A_b q))`` with ``A_f = rownorm(A)``, ``A_b = rownorm(A^T)``.
``LaneTEGCN``: messages from the traffic-element queries, ``q + relu(W_t (rownorm(sigmoid(lt)) te_q))``
with the previous layer's lane-TE logits (detached). ``LaneTETopology``: the lane-TE logits.
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F
from torch import nn

from .coords import inverse_sigmoid
from .mlp import mlp


def _softplus_inv(y: float) -> float:
    return y + math.log(-math.expm1(-y))


def _rownorm(A: torch.Tensor) -> torch.Tensor:
    return A / A.sum(-1, keepdim=True).clamp(min=1e-6)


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


class LaneSimilarity(nn.Module):
    """Similarity logits of one decoder layer: q (B, Q, D) -> (B, Q, Q)."""

    def __init__(self, dim: int) -> None:
        super().__init__()
        self.src = mlp(dim, dim, dim)
        self.dst = mlp(dim, dim, dim)
        self.pair = PairMLP(dim)

    def forward(self, q: torch.Tensor) -> torch.Tensor:
        return self.pair(self.src(q), self.dst(q))


class TopologyFusion(nn.Module):
    """TopoLogic's geometric distance topology and its fusion with the similarity (module docstring)."""

    def __init__(self, p_init: float = 2.0, w_init: float = 10.0) -> None:
        super().__init__()
        self._p = nn.Parameter(torch.tensor(_softplus_inv(p_init)))
        self._w = nn.Parameter(torch.tensor(_softplus_inv(w_init)))
        self._l1 = nn.Parameter(torch.tensor(_softplus_inv(1.0)))
        self._l2 = nn.Parameter(torch.tensor(_softplus_inv(1.0)))

    def geometric(self, points_m: torch.Tensor) -> torch.Tensor:
        """points_m (B, Q, K, >=2) metres -> T_geo (B, Q, Q), diagonal 0; the points are detached."""
        p = points_m.detach().to(torch.promote_types(points_m.dtype, torch.float32))
        d = torch.cdist(p[:, :, -1, :2], p[:, :, 0, :2])  # end of i -> start of j, metres
        P, w = F.softplus(self._p), F.softplus(self._w)
        eye = torch.eye(d.shape[-1], device=d.device, dtype=d.dtype)
        return torch.exp(-(d + 1e-6).pow(P) / w) * (1 - eye)

    def forward(self, sim: torch.Tensor, points_m: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """sim (B, Q, Q) logits, points_m (B, Q, K, 3) metres -> (fused logits (B, Q, Q), adjacency A (B, Q, Q))."""
        l1, l2 = F.softplus(self._l1), F.softplus(self._l2)
        A = l1 * torch.sigmoid(sim.detach()) + l2 * self.geometric(points_m)
        return inverse_sigmoid(A / (l1 + l2)), A


class LaneGCN(nn.Module):
    """Directed graph convolution over the lanes: separate successor and predecessor weights."""

    def __init__(self, dim: int) -> None:
        super().__init__()
        self.fwd = nn.Linear(dim, dim)
        self.bwd = nn.Linear(dim, dim, bias=False)

    def forward(self, q: torch.Tensor, A: torch.Tensor) -> torch.Tensor:
        A = A.to(q.dtype)
        return q + F.relu(self.fwd(_rownorm(A) @ q) + self.bwd(_rownorm(A.transpose(1, 2)) @ q))


class LaneTEGCN(nn.Module):
    """Messages from the traffic-element queries to the lanes along the (detached) lane-TE topology."""

    def __init__(self, dim: int) -> None:
        super().__init__()
        self.proj = nn.Linear(dim, dim)

    def forward(self, q: torch.Tensor, te_q: torch.Tensor, lt_logits: torch.Tensor) -> torch.Tensor:
        A = torch.sigmoid(lt_logits.detach()).to(q.dtype)
        return q + F.relu(self.proj(_rownorm(A) @ te_q))


class LaneTETopology(nn.Module):
    """Lane-TE logits (B, Q, Qt) = MLP([MLP_l(lane_q), MLP_t(te_q)])."""

    def __init__(self, dim: int) -> None:
        super().__init__()
        self.lane = mlp(dim, dim, dim)
        self.te = mlp(dim, dim, dim)
        self.pair = PairMLP(dim)

    def forward(self, lane_q: torch.Tensor, te_q: torch.Tensor) -> torch.Tensor:
        return self.pair(self.lane(lane_q), self.te(te_q))

"""Deformable cross-attention from the lane queries to the BEV features (Deformable DETR, one
level), in plain PyTorch with ``grid_sample`` like the BEV encoder's spatial cross-attention.

Each query has R reference points (normalised BEV (u, v)); per head, ``deform_points`` learned
offsets (in BEV feature cells) around each reference point give the sampling locations, and learned
weights (softmax over the R x P samples of a head) mix the bilinearly sampled values:
``out_q = W_o concat_h sum_{r,p} a_{hqrp} V_h(ref_qr + dp_{hqrp})``. The BEV feature grid is
row-major with row 0 the front (u = 1) and column 0 the left (v = 1), so ``grid_sample``'s
(x, y) = (1 - v, 1 - u) rescaled to [-1, 1].

With ``regions`` (LaneSegNet's lane attention, heads-to-regions) each head samples around its own
share of the reference points only instead of around all of them: with R references and H heads,
head h takes references ``h * R // H`` .. ``h * R // H + max(1, R // H) - 1`` (the boundary points
of a lane segment, left ones first: each head looks at one stretch of one boundary).
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F
from torch import nn


def uv_to_grid(uv: torch.Tensor) -> torch.Tensor:
    """Normalised BEV (u, v) -> ``grid_sample`` (x, y) in [-1, 1] over the row-major BEV grid.

    Shape:
        - uv: :math:`(*, 2)`; output :math:`(*, 2)`.
    """
    return torch.stack([1 - 2 * uv[..., 1], 1 - 2 * uv[..., 0]], dim=-1)


class BEVDeformableAttention(nn.Module):
    """query (B, Q, D), value (B, h * w, D) row-major, refs (B, Q, R, 2) normalised (u, v) -> (B, Q, D)."""

    def __init__(self, dim: int, heads: int, n_refs: int, n_points: int, bev_hw: tuple[int, int],
                 regions: bool = False) -> None:
        super().__init__()
        self.dim, self.heads, self.n_refs, self.n_points, self.bev_hw = dim, heads, n_refs, n_points, bev_hw
        if regions and n_refs % heads and heads % n_refs:
            raise ValueError(f"heads-to-regions attention needs heads ({heads}) and reference points ({n_refs}) "
                             "to divide one another")
        per_head = max(1, n_refs // heads) if regions else n_refs  # references each head samples around
        if regions:
            first = torch.arange(heads) * n_refs // heads
            self.register_buffer("region", first[:, None] + torch.arange(per_head)[None], persistent=False)
        else:
            self.region = None
        self.per_head = per_head
        self.offsets = nn.Linear(dim, heads * per_head * n_points * 2)
        self.weights = nn.Linear(dim, heads * per_head * n_points)
        self.value_proj = nn.Linear(dim, dim)
        self.out_proj = nn.Linear(dim, dim)
        nn.init.zeros_(self.offsets.weight)
        # Deformable DETR's start: head h looks along direction 2 pi h / H, point p at p cells (the first
        # point on the reference point itself)
        ang = torch.arange(heads, dtype=torch.float32) * (2 * math.pi / heads)
        d = torch.stack([ang.cos(), ang.sin()], -1)  # (H, 2)
        bias = d[:, None, None, :] * torch.arange(n_points, dtype=torch.float32)[None, None, :, None]
        with torch.no_grad():
            self.offsets.bias.copy_(bias.expand(heads, per_head, n_points, 2).reshape(-1))
        nn.init.zeros_(self.weights.weight)
        nn.init.zeros_(self.weights.bias)

    def forward(self, query: torch.Tensor, value: torch.Tensor, refs: torch.Tensor) -> torch.Tensor:
        B, Q, D = query.shape
        h, w = self.bev_hw
        H, P = self.heads, self.n_points
        if refs.shape != (B, Q, self.n_refs, 2) or value.shape != (B, h * w, D):
            raise ValueError(f"refs must be ({B}, {Q}, {self.n_refs}, 2) and value ({B}, {h * w}, {D}), got "
                             f"{tuple(refs.shape)} and {tuple(value.shape)}")
        R = self.per_head
        dh = D // H
        v = self.value_proj(value).view(B, h, w, H, dh).permute(0, 3, 4, 1, 2).reshape(B * H, dh, h, w)
        off = self.offsets(query).view(B, Q, H, R, P, 2)
        # offsets are (du, dv) in feature cells: u spans h rows, v spans w columns
        off = off / torch.tensor([h, w], dtype=off.dtype, device=off.device)
        own = refs[:, :, None, :, :] if self.region is None else refs[:, :, self.region]  # (B, Q, 1 or H, R, 2)
        loc = own[:, :, :, :, None, :].to(off.dtype) + off  # (B, Q, H, R, P, 2) normalised (u, v)
        grid = uv_to_grid(loc).permute(0, 2, 1, 3, 4, 5).reshape(B * H, Q, R * P, 2)
        sampled = F.grid_sample(v, grid.to(v.dtype), mode="bilinear", padding_mode="zeros", align_corners=False)
        attn = self.weights(query).view(B, Q, H, R * P).softmax(-1)  # (B, Q, H, R * P)
        sampled = sampled.view(B, H, dh, Q, R * P)
        out = torch.einsum("bhdqk,bqhk->bqhd", sampled, attn.to(sampled.dtype)).reshape(B, Q, D)
        return self.out_proj(out)

"""Sinusoidal position encodings."""

from __future__ import annotations

import math

import torch
from torch import nn


def sine_embed(pos: torch.Tensor, num_feats: int, temperature: float = 10000.0) -> torch.Tensor:
    """DETR-style sine encoding of coordinates in [0, 1].

    pos (..., k) -> (..., k * num_feats); num_feats must be even. Each coordinate is scaled by 2*pi
    and encoded with interleaved sin/cos at ``num_feats / 2`` frequencies.
    """
    if num_feats % 2:
        raise ValueError("num_feats must be even")
    dim_t = torch.arange(num_feats // 2, device=pos.device, dtype=pos.dtype)
    dim_t = temperature ** (2 * dim_t / num_feats)
    x = pos[..., None] * (2 * math.pi) / dim_t  # (..., k, nf/2)
    emb = torch.stack([x.sin(), x.cos()], dim=-1).flatten(-2)  # (..., k, nf)
    return emb.flatten(-2)


def grid_sine_2d(h: int, w: int, dim: int, device=None, dtype=torch.float32) -> torch.Tensor:
    """(h * w, dim) fixed 2D sine encoding of a row-major grid (half the channels per axis)."""
    if dim % 4:
        raise ValueError("dim must be divisible by 4")
    ys = (torch.arange(h, device=device, dtype=dtype) + 0.5) / h
    xs = (torch.arange(w, device=device, dtype=dtype) + 0.5) / w
    grid = torch.stack(torch.meshgrid(ys, xs, indexing="ij"), dim=-1).reshape(h * w, 2)
    return sine_embed(grid, dim // 2)


class SinePosEmbed(nn.Module):
    """``Sinpos``: sine encoding of k-dim coordinates in [0, 1] followed by a 2-layer MLP to ``dim``."""

    def __init__(self, in_dims: int, dim: int, num_feats: int = 32) -> None:
        super().__init__()
        self.num_feats = num_feats
        self.mlp = nn.Sequential(nn.Linear(in_dims * num_feats, dim), nn.ReLU(inplace=True), nn.Linear(dim, dim))

    def forward(self, pos: torch.Tensor) -> torch.Tensor:
        return self.mlp(sine_embed(pos, self.num_feats))

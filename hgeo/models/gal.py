"""GAL: geometry-prior attention layer.

Inputs: the prior BEV ``prior_bev (B, C, Hp, Wp)`` (per-class evidence in [0, 1]). Occupied cells are
those whose max class evidence exceeds ``occupancy_threshold``; at most N_o = ``num_occupied`` per
sample are kept, highest evidence first (top-k), the rest are padding (``valid`` False).
- ``M_o (B, N_o, C)``: one-hot (multi-hot if several classes exceed the threshold) occupancy,
- ``M_p (B, N_o, 2)``: cell centre positions in normalised BEV coordinates (u, v).
``M_emb = MCE(M_o)`` (two linear layers), ``M_pos = Sinpos(M_p)``; keys = values = ``M_emb + M_pos``.
``D_m (B, Q, N_o)``: Euclidean distance from each query's current centerline points to each occupied
cell, minimised over the points, in normalised (u, v) by default (``distance_unit="normalized"``) or
metres (``"meters"``). Attention: queries are the lane queries, additive bias ``-D_m / k`` (k = 0.1),
padding keys get a large finite negative bias; a sample with no occupied cell gets a zero update.
"""

from __future__ import annotations

import torch
from torch import nn

from .config import ModelConfig
from .coords import bev_cell_uv
from .positional import SinePosEmbed


def occupied_cells(prior_bev: torch.Tensor, num_occupied: int, threshold: float):
    """prior_bev (B, C, H, W) -> M_o (B, N_o, C) float, M_p (B, N_o, 2) normalised (u, v), valid (B, N_o) bool.

    N_o = min(num_occupied, H * W); cells sorted by evidence (descending)."""
    _, C, H, W = prior_bev.shape
    flat = prior_bev.flatten(2)  # (B, C, HW)
    evidence = flat.max(1).values  # (B, HW)
    n = min(num_occupied, H * W)
    top, idx = evidence.topk(n, dim=1)
    valid = top > threshold
    cls = torch.gather(flat, 2, idx[:, None, :].expand(-1, C, -1)).transpose(1, 2)  # (B, n, C)
    m_o = (cls > threshold).to(prior_bev.dtype) * valid[..., None].to(prior_bev.dtype)
    uv = bev_cell_uv(H, W, device=prior_bev.device, dtype=prior_bev.dtype).reshape(H * W, 2)
    m_p = uv[idx]  # (B, n, 2)
    return m_o, m_p, valid


def distance_mask(points: torch.Tensor, m_p: torch.Tensor, scale: torch.Tensor | None = None) -> torch.Tensor:
    """points (B, Q, K, >=2) normalised, m_p (B, N_o, 2) normalised -> D_m (B, Q, N_o).

    ``D_m[b, q, n] = min_k || (points[b, q, k, :2] - m_p[b, n]) * scale ||_2``; ``scale`` (2,) converts
    the normalised axes to the distance unit (None: normalised units)."""
    diff = points[:, :, :, None, :2] - m_p[:, None, None, :, :]  # (B, Q, K, N_o, 2)
    if scale is not None:
        diff = diff * scale
    return diff.norm(dim=-1).min(dim=2).values


class GAL(nn.Module):
    def __init__(self, cfg: ModelConfig) -> None:
        super().__init__()
        D = cfg.embed_dim
        self.cfg = cfg
        self.mce = nn.Sequential(nn.Linear(cfg.prior_channels, D), nn.ReLU(inplace=True), nn.Linear(D, D))
        self.pos = SinePosEmbed(2, D)
        self.attn = nn.MultiheadAttention(D, cfg.num_heads, dropout=cfg.dropout, batch_first=True)
        self.norm = nn.LayerNorm(D)
        self.ffn = nn.Sequential(nn.Linear(D, cfg.ffn_dim), nn.ReLU(inplace=True), nn.Linear(cfg.ffn_dim, D))
        self.norm2 = nn.LayerNorm(D)
        if cfg.gal.distance_unit == "meters":
            span = torch.tensor([cfg.bev_x_range[1] - cfg.bev_x_range[0], cfg.bev_y_range[1] - cfg.bev_y_range[0]])
        else:
            span = torch.ones(2)
        self.register_buffer("scale", span, persistent=False)

    def forward(self, q: torch.Tensor, q_pos: torch.Tensor, points: torch.Tensor, prior_bev: torch.Tensor) -> torch.Tensor:
        """q, q_pos (B, Q, D); points (B, Q, K, 3) normalised current points; prior_bev (B, C, H, W) -> q (B, Q, D)."""
        g = self.cfg.gal
        m_o, m_p, valid = occupied_cells(prior_bev, g.num_occupied, g.occupancy_threshold)
        kv = self.mce(m_o) + self.pos(m_p)
        if g.detach_points:
            points = points.detach()
        d_m = distance_mask(points, m_p, self.scale.to(points.dtype))
        bias = (-d_m / g.k).to(q.dtype)
        bias = bias.masked_fill(~valid[:, None, :], torch.finfo(q.dtype).min / 4)  # finite: no NaN when all are padding
        bias = bias.repeat_interleave(self.cfg.num_heads, dim=0)  # (B * heads, Q, N_o)
        out = self.attn(q + q_pos, kv, kv, attn_mask=bias, need_weights=False)[0]
        out = out * valid.any(1).to(out.dtype)[:, None, None]
        q = self.norm(q + out)
        return self.norm2(q + self.ffn(q))

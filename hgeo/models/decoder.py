"""DETR-style centerline decoder with per-layer heads, TopoLogic topology, GAD and GAL.

Per layer l (1..L): [graph conv with the previous layer's fused adjacency] -> [GAD: P_c from the
query, query position Sinpos(P_c); otherwise a learned query position] -> self-attention ->
cross-attention over the BEV features -> FFN -> heads (logit, 11 x 3 points in normalised BEV
coordinates) -> [GAL after layer ``gal.layer``, using this layer's points; after the last layer the
heads are re-run on the GAL-updated queries] -> lane-lane topology (logits, fused adjacency).
"""

from __future__ import annotations

import torch
from torch import nn

from .config import ModelConfig
from .coords import inverse_sigmoid
from .gal import GAL
from .gcl import GADHeads
from .positional import SinePosEmbed
from .topology import LaneTopology


class DecoderLayer(nn.Module):
    """Post-norm DETR decoder layer: self-attn, cross-attn, FFN; ``q_pos`` added to attention queries/keys."""

    def __init__(self, dim: int, heads: int, ffn: int, dropout: float) -> None:
        super().__init__()
        self.self_attn = nn.MultiheadAttention(dim, heads, dropout=dropout, batch_first=True)
        self.cross_attn = nn.MultiheadAttention(dim, heads, dropout=dropout, batch_first=True)
        self.ffn = nn.Sequential(nn.Linear(dim, ffn), nn.ReLU(inplace=True), nn.Linear(ffn, dim))
        self.n1, self.n2, self.n3 = nn.LayerNorm(dim), nn.LayerNorm(dim), nn.LayerNorm(dim)

    def forward(self, q, q_pos, mem, mem_pos):
        x = q + q_pos
        q = self.n1(q + self.self_attn(x, x, q, need_weights=False)[0])
        q = self.n2(q + self.cross_attn(q + q_pos, mem + mem_pos, mem, need_weights=False)[0])
        return self.n3(q + self.ffn(q))


class LaneDecoder(nn.Module):
    def __init__(self, cfg: ModelConfig) -> None:
        super().__init__()
        self.cfg = cfg
        D, Q, K, L = cfg.embed_dim, cfg.num_queries, cfg.num_points, cfg.decoder_layers
        self.query = nn.Parameter(torch.randn(Q, D) * 0.02)
        ref = torch.zeros(Q, 3)
        ref[:, :2].uniform_(-1.5, 1.5)  # logits of the initial reference (u, v); w = 0.5 (z = mid of z_range)
        self.ref = nn.Parameter(ref)
        self.layers = nn.ModuleList(DecoderLayer(D, cfg.num_heads, cfg.ffn_dim, cfg.dropout) for _ in range(L))
        self.cls = nn.ModuleList(nn.Linear(D, 1) for _ in range(L))
        for c in self.cls:
            nn.init.constant_(c.bias, -2.0)
        if cfg.gcl.gad:
            self.gad = nn.ModuleList(GADHeads(D, K) for _ in range(L))
            self.center_pos = SinePosEmbed(3, D)
        else:
            self.query_pos = nn.Parameter(torch.randn(Q, D) * 0.02)
            self.reg = nn.ModuleList(
                nn.Sequential(nn.Linear(D, D), nn.ReLU(inplace=True), nn.Linear(D, K * 3)) for _ in range(L)
            )
        self.topology = nn.ModuleList(LaneTopology(D, propagates=l < L - 1) for l in range(L))
        self.gal = GAL(cfg) if cfg.gal.enabled else None

    def _heads(self, l: int, q: torch.Tensor, p_r: torch.Tensor, p_c: torch.Tensor | None) -> dict:
        B, Q, _ = q.shape
        out = {"logits": self.cls[l](q).squeeze(-1)}
        if p_c is not None:
            out["points"] = self.gad[l].instance(q, p_c)
            out["center"] = p_c
        else:
            delta = self.reg[l](q).view(B, Q, self.cfg.num_points, 3)
            out["points"] = torch.sigmoid(delta + inverse_sigmoid(p_r)[:, :, None, :])
        return out

    def forward(self, bev: torch.Tensor, bev_pos: torch.Tensor, prior_bev: torch.Tensor | None) -> tuple[list[dict], torch.Tensor]:
        """bev (B, N, D), bev_pos (1, N, D), prior_bev (B, C, H, W) -> (per-layer dicts, final queries (B, Q, D)).

        Each dict: ``logits (B, Q)``, ``points (B, Q, K, 3)`` normalised, ``topology (B, Q, Q)`` logits,
        and ``center (B, Q, 3)`` normalised when GAD is on."""
        B = bev.shape[0]
        q = self.query[None].expand(B, -1, -1)
        p_r = torch.sigmoid(self.ref)[None].expand(B, -1, -1)
        outs: list[dict] = []
        A = None
        L = len(self.layers)
        for l, layer in enumerate(self.layers):
            if A is not None:
                q = self.topology[l - 1].propagate(q, A)
            p_c = None
            if self.cfg.gcl.gad:
                p_c = self.gad[l].center(q, p_r)
                q_pos = self.center_pos(p_c)
            else:
                q_pos = self.query_pos[None].expand(B, -1, -1)
            q = layer(q, q_pos, bev, bev_pos)
            pred = self._heads(l, q, p_r, p_c)
            if self.gal is not None and l + 1 == self.cfg.gal.layer:
                if prior_bev is None:
                    raise ValueError("GAL is enabled but the batch has no prior_bev")
                q = self.gal(q, q_pos, pred["points"], prior_bev)
                if l == L - 1:
                    pred = self._heads(l, q, p_r, p_c)
            pred["topology"], A = self.topology[l](q, pred["points"])
            outs.append(pred)
            p_r = (p_c if p_c is not None else pred["points"].mean(2)).detach().clamp(1e-3, 1 - 1e-3)
        return outs, q

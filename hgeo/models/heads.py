"""Traffic-element head: DETR-style decoder on CAM_FRONT features."""

from __future__ import annotations

import torch
from torch import nn

from .config import ModelConfig
from .decoder_core import DecoderLayer
from .positional import grid_sine_2d


class TEHead(nn.Module):
    """front (B, D, h, w) -> logits (B, Qt, num_te_classes + 1) (no-object last), boxes (B, Qt, 4)
    normalised cxcywh (sigmoid), queries (B, Qt, D)."""

    def __init__(self, cfg: ModelConfig) -> None:
        super().__init__()
        D = cfg.embed_dim
        self.query = nn.Parameter(torch.randn(cfg.num_te_queries, D) * 0.02)
        self.query_pos = nn.Parameter(torch.randn(cfg.num_te_queries, D) * 0.02)
        self.layers = nn.ModuleList(DecoderLayer(D, cfg.num_heads, cfg.ffn_dim, cfg.dropout) for _ in range(cfg.te_layers))
        self.cls = nn.Linear(D, cfg.num_te_classes + 1)
        self.box = nn.Sequential(nn.Linear(D, D), nn.ReLU(inplace=True), nn.Linear(D, 4))

    def forward(self, front: torch.Tensor):
        B, D, h, w = front.shape
        mem = front.flatten(2).transpose(1, 2)
        pos = grid_sine_2d(h, w, D, device=front.device, dtype=front.dtype)[None]
        q = self.query[None].expand(B, -1, -1)
        qp = self.query_pos[None].expand(B, -1, -1)
        for layer in self.layers:
            q = layer(q, qp, mem, pos)
        return self.cls(q), torch.sigmoid(self.box(q)), q

"""BEV context neck: residual dilated convolutions over the BEV feature grid (``ModelConfig.bev_neck``).

The decoder's deformable attention reads a few sampled points per query. Each BEV cell of the
embedded prior (``PriorEmbedding``) sees about 3 cells (6 m) of the map around it, so a query that
regresses a 40 m lane from a handful of samples must guess most of the lane's shape from its own
weights, which is a layout it has memorised. The neck widens every cell's view before the decoder
reads it: block ``i`` is ``x + conv3x3(relu(gn(conv3x3_d(x))))`` with dilation ``d`` cycling through
``DILATIONS``: a block reaches d + 1 cells further, so 4 blocks see 2 * (2 + 3 + 5 + 9) + 1 = 39 cells
(78 m at 2 m cells). The
convolutions are translation-equivariant: what a block learns about a lane at one place holds at
every other. Not in TopoLogic or the paper; off by default (``bev_neck = 0``).
"""

from __future__ import annotations

import torch
from torch import nn

#: the dilation of block i is DILATIONS[i % len(DILATIONS)]
DILATIONS = (1, 2, 4, 8)


class _Block(nn.Module):
    def __init__(self, dim: int, dilation: int) -> None:
        super().__init__()
        self.body = nn.Sequential(
            nn.Conv2d(dim, dim, 3, padding=dilation, dilation=dilation), nn.GroupNorm(8 if dim % 8 == 0 else 1, dim),
            nn.ReLU(inplace=True), nn.Conv2d(dim, dim, 3, padding=1))
        nn.init.zeros_(self.body[-1].weight)  # every block starts as the identity: the neck adds context gradually
        nn.init.zeros_(self.body[-1].bias)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return x + self.body(x)


class BEVNeck(nn.Module):
    """BEV features (B, bev_h * bev_w, D), row-major -> the same shape, each cell with a wider view.

    Args:
        dim: the feature width D.
        grid: (bev_h, bev_w).
        blocks: residual blocks (>= 1).

    Shape:
        - input and output: :math:`(B, bev_h \\cdot bev_w, D)`.
    """

    def __init__(self, dim: int, grid: tuple[int, int], blocks: int) -> None:
        super().__init__()
        if blocks < 1:
            raise ValueError(f"blocks must be >= 1, got {blocks}")
        self.grid = tuple(grid)
        self.blocks = nn.Sequential(*(_Block(dim, DILATIONS[i % len(DILATIONS)]) for i in range(blocks)))

    def forward(self, bev: torch.Tensor) -> torch.Tensor:
        h, w = self.grid
        if bev.dim() != 3 or bev.shape[1] != h * w:
            raise ValueError(f"bev must be (B, {h * w}, D) for the {h}x{w} grid, got {tuple(bev.shape)}")
        B, _, D = bev.shape
        x = bev.transpose(1, 2).reshape(B, D, h, w)
        return self.blocks(x).flatten(2).transpose(1, 2)


def build_neck(cfg) -> BEVNeck | None:
    """The neck a ``ModelConfig`` asks for (``bev_neck`` blocks on its ``bev_h`` x ``bev_w`` grid), or None."""
    return BEVNeck(cfg.embed_dim, (cfg.bev_h, cfg.bev_w), cfg.bev_neck) if cfg.bev_neck else None


__all__ = ["DILATIONS", "BEVNeck", "build_neck"]

"""Small ResNet-style backbone with an FPN-lite neck (torch only, no torchvision)."""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn


def _norm(c: int) -> nn.GroupNorm:
    return nn.GroupNorm(min(8, c), c)


class BasicBlock(nn.Module):
    def __init__(self, cin: int, cout: int, stride: int) -> None:
        super().__init__()
        self.conv1 = nn.Conv2d(cin, cout, 3, stride, 1, bias=False)
        self.n1 = _norm(cout)
        self.conv2 = nn.Conv2d(cout, cout, 3, 1, 1, bias=False)
        self.n2 = _norm(cout)
        self.down = None
        if stride != 1 or cin != cout:
            self.down = nn.Sequential(nn.Conv2d(cin, cout, 1, stride, bias=False), _norm(cout))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        idt = x if self.down is None else self.down(x)
        y = F.relu(self.n1(self.conv1(x)), inplace=True)
        return F.relu(self.n2(self.conv2(y)) + idt, inplace=True)


class Backbone(nn.Module):
    """images (N, 3, H, W) -> features (N, out_dim, ceil(H/8), ceil(W/8)).

    Stem (stride 2) then three BasicBlock stages at strides 4, 8, 16 with ``channels[1:]``;
    FPN-lite: 1x1 laterals of the stride-8 and stride-16 maps, top-down upsample-add, 3x3 smooth.
    """

    def __init__(self, channels: tuple[int, ...], out_dim: int) -> None:
        super().__init__()
        c0, c1, c2, c3 = channels
        self.stem = nn.Sequential(nn.Conv2d(3, c0, 3, 2, 1, bias=False), _norm(c0), nn.ReLU(inplace=True))
        self.layer1 = BasicBlock(c0, c1, 2)
        self.layer2 = BasicBlock(c1, c2, 2)
        self.layer3 = BasicBlock(c2, c3, 2)
        self.lat2 = nn.Conv2d(c2, out_dim, 1)
        self.lat3 = nn.Conv2d(c3, out_dim, 1)
        self.smooth = nn.Conv2d(out_dim, out_dim, 3, 1, 1)

    def forward(self, x: torch.Tensor, keys: list | None = None) -> torch.Tensor:
        """``keys`` (one per image, for backbones that cache) are not used: this one is trained."""
        x = self.layer1(self.stem(x))
        c2 = self.layer2(x)
        c3 = self.layer3(c2)
        p2 = self.lat2(c2) + F.interpolate(self.lat3(c3), size=c2.shape[-2:], mode="nearest")
        return self.smooth(p2)

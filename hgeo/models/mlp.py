"""The two-layer perceptron of the GCL and topology heads."""

from __future__ import annotations

from torch import nn


def mlp(i: int, h: int, o: int) -> nn.Sequential:
    """``Linear(i, h) -> ReLU -> Linear(h, o)``."""
    return nn.Sequential(nn.Linear(i, h), nn.ReLU(inplace=True), nn.Linear(h, o))


__all__ = ["mlp"]

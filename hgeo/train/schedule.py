"""Linear warmup + cosine decay learning-rate schedule."""

from __future__ import annotations

import math

import torch


def lr_factor(step: int, total_steps: int, warmup_steps: int, min_ratio: float = 0.0) -> float:
    """Multiplier of the peak lr for optimiser step `step` (0-based).

    Warmup: `(step + 1) / warmup_steps` for `step < warmup_steps` (never 0, so the first step moves).
    Then cosine from 1 down to `min_ratio` at `total_steps - 1`.
    """
    if warmup_steps > 0 and step < warmup_steps:
        return (step + 1) / warmup_steps
    decay = max(1, total_steps - 1 - warmup_steps)
    t = min(1.0, max(0.0, (step - warmup_steps) / decay))
    return min_ratio + (1.0 - min_ratio) * 0.5 * (1.0 + math.cos(math.pi * t))


def warmup_cosine(optimizer: torch.optim.Optimizer, total_steps: int, warmup_steps: int,
                  min_ratio: float = 0.0) -> torch.optim.lr_scheduler.LambdaLR:
    return torch.optim.lr_scheduler.LambdaLR(
        optimizer, lambda s: lr_factor(s, total_steps, warmup_steps, min_ratio))

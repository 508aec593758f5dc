"""The training sampler: a seeded permutation per epoch, strided over the DDP ranks, that can start
mid-epoch so that a resumed run sees the same batches."""

from __future__ import annotations

import math

import torch


class EpochSampler(torch.utils.data.Sampler):
    """Seeded per-epoch permutation (rank-strided under DDP) that can start mid-epoch (exact resume).

    Every rank gets `per_rank()` indices an epoch: the permutation is padded by repeating it, as
    `torch.utils.data.DistributedSampler` does.
    """

    def __init__(self, n: int, seed: int, rank: int = 0, world: int = 1):
        self.n, self.seed, self.rank, self.world = n, seed, rank, world
        self.epoch, self.start = 0, 0

    def set_position(self, epoch: int, start: int) -> None:
        """Iterate epoch `epoch` from this rank's `start`-th index on."""
        self.epoch, self.start = epoch, start

    def per_rank(self) -> int:
        return math.ceil(self.n / self.world)

    def __iter__(self):
        g = torch.Generator().manual_seed(self.seed * 1000003 + self.epoch)
        order = torch.randperm(self.n, generator=g).tolist()
        total = self.per_rank() * self.world
        order = (order * (total // max(1, len(order)) + 1))[:total]  # pad like DistributedSampler
        mine = order[self.rank::self.world]
        return iter(mine[self.start:])

    def __len__(self) -> int:
        return self.per_rank() - self.start

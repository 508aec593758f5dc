"""`train.cache_in_memory`: a dataset wrapper that loads each sample once."""

from __future__ import annotations

import torch


class MemoryCache(torch.utils.data.Dataset):
    """Keeps each sample of `ds` after its first load (single-process loading only: the samples that
    DataLoader workers load stay in the workers)."""

    def __init__(self, ds):
        self.ds, self.items = ds, {}

    def __len__(self):
        return len(self.ds)

    def __getitem__(self, i):
        if i not in self.items:
            self.items[i] = self.ds[i]
        return self.items[i]

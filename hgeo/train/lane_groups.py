"""``WithLaneGroups``: training samples that carry their GT lanes' GCL groups, computed once per frame.

The groups (``hgeo.models.gcl.group_lanes``: curved, or one of two straight orientations) depend only
on a frame's GT lanes and the ``[model.gcl]`` grouping settings, so the 2-means behind them runs once
per frame and process instead of at every step; ``collate`` pads them into ``Batch.lane_groups`` and
``Criterion`` uses them as they are.
"""

from __future__ import annotations

import torch
from torch.utils.data import Dataset

from hgeo.models.config import GCLConfig
from hgeo.models.gcl import group_lanes


class WithLaneGroups(Dataset):
    """``ds[i]`` plus ``lane_groups (n,)`` int64 (one per row of ``lanes (n, 11, 3)``).

    Args:
        ds: a dataset of ``OpenLaneDataset`` sample dicts.
        gcl: the grouping settings (``ModelConfig.gcl``).
    """

    def __init__(self, ds, gcl: GCLConfig):
        self.ds, self.gcl, self.groups = ds, gcl, {}

    def __len__(self) -> int:
        return len(self.ds)

    def __getitem__(self, i: int) -> dict:
        sample = self.ds[i]
        if i not in self.groups:
            lanes = torch.as_tensor(sample["lanes"], dtype=torch.float32)
            self.groups[i] = group_lanes(lanes, torch.ones(len(lanes), dtype=torch.bool), self.gcl)
        return {**sample, "lane_groups": self.groups[i].clone()}


__all__ = ["WithLaneGroups"]

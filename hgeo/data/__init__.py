"""Data pipeline of hgeo: the OpenLane-V2 dataset, the road-structure prior, batches.

The configs are imported with the package; the torch-backed names on first use, so that the run
config (`hgeo.train.config.Config`) can be read without torch.
"""

from importlib import import_module

from hgeo.data.config import DataConfig, PriorConfig

#: torch-backed name -> its module in this package
_LAZY = {"CAMERAS": "batch", "Batch": "batch", "collate": "batch", "OpenLaneDataset": "dataset"}

__all__ = ["CAMERAS", "Batch", "DataConfig", "OpenLaneDataset", "PriorConfig", "collate"]


def __getattr__(name: str):
    if name not in _LAZY:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    return getattr(import_module(f"{__name__}.{_LAZY[name]}"), name)

"""Data pipeline of hgeo: the OpenLane-V2 dataset, the road-structure prior, batches."""

from hgeo.data.batch import CAMERAS, Batch, collate
from hgeo.data.config import DataConfig, PriorConfig
from hgeo.data.dataset import OpenLaneDataset

__all__ = ["CAMERAS", "Batch", "DataConfig", "OpenLaneDataset", "PriorConfig", "collate"]

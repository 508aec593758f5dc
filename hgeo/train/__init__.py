"""Training and evaluation of HGeo-TopoMap: `hgeo train`, `hgeo eval`."""

from hgeo.train.config import TrainConfig

__all__ = ['TrainConfig']

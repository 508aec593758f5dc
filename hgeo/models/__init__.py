"""HGeo-TopoMap model: TopoLogic-style baseline with GAL and GCL (docs/hgeo_design.md)."""

from .config import GALConfig, GCLConfig, LossWeights, MatcherCosts, ModelConfig, tiny_config
from .criterion import Criterion, loss_names, total_loss
from .matcher import HungarianMatcher
from .model import Outputs, TopoModel
from .summary import parameter_counts

__all__ = [
    "Criterion", "GALConfig", "GCLConfig", "HungarianMatcher", "LossWeights", "MatcherCosts", "ModelConfig",
    "Outputs", "TopoModel", "loss_names", "parameter_counts", "tiny_config", "total_loss",
]

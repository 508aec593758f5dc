"""HGeo-TopoMap model: TopoLogic-style baseline with GAL and GCL (docs/hgeo_design.md).

The configs are imported with the package; the torch-backed names on first use, so that the run
config (`hgeo.train.config.Config`) can be read without torch.
"""

from importlib import import_module

from .config import GALConfig, GCLConfig, LossWeights, MatcherCosts, ModelConfig, tiny_config

#: torch-backed name -> its module in this package
_LAZY = {"Criterion": "criterion", "loss_names": "criterion", "total_loss": "criterion",
         "HungarianMatcher": "matcher", "Outputs": "model", "TopoModel": "model", "parameter_counts": "summary"}

__all__ = [
    "Criterion", "GALConfig", "GCLConfig", "HungarianMatcher", "LossWeights", "MatcherCosts", "ModelConfig",
    "Outputs", "TopoModel", "loss_names", "parameter_counts", "tiny_config", "total_loss",
]


def __getattr__(name: str):
    if name not in _LAZY:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    return getattr(import_module(f"{__name__}.{_LAZY[name]}"), name)

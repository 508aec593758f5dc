"""The model a config describes: ``build_model(model_cfg) -> (model, criterion, loss weights)``.

Training (`hgeo.train.loop`) builds it from the run's config, `hgeo.train.checkpoint.load_model`
from the config stored in a checkpoint; tests pass a stand-in factory with the same signature.
"""

from __future__ import annotations

from pathlib import Path

from hgeo.models import Criterion, HungarianMatcher, TopoModel
from hgeo.models.segmenter_backbone import SegmenterBackbone
from hgeo.segmenter.checkpoint import SegCheckpointError, load


def build_model(model_cfg):
    """(model, criterion, loss weights) of the real model."""
    model = TopoModel(model_cfg, backbone=_backbone(model_cfg))
    criterion = Criterion(HungarianMatcher(model_cfg), model_cfg)
    return model, criterion, model_cfg.loss_weights


def _backbone(model_cfg):
    """The image backbone ``model.backbone.init`` names, or None (the default ``Backbone``).

    Raises:
        ValueError: ``init = "segmenter:PATH"`` and PATH is not a segmenter checkpoint (one line).
    """
    path = model_cfg.backbone.segmenter_path
    if not path:
        return None
    try:
        unet, _, _ = load(path)
    except SegCheckpointError as e:
        raise ValueError(f"model.backbone.init: {e}") from None
    st = Path(path).stat()
    store = _FEATURE_STORES.setdefault((str(Path(path).resolve()), st.st_mtime_ns, st.st_size), {})
    return SegmenterBackbone(unet, model_cfg.embed_dim, frozen=model_cfg.backbone.frozen,
                             cache=model_cfg.backbone.cache, store=store)


#: frozen segmenter features per checkpoint file (path, mtime, size), shared by the models built in this process
_FEATURE_STORES: dict = {}

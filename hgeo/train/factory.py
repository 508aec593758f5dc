"""The model a config describes: ``build_model(model_cfg) -> (model, criterion, loss weights)``, and
the data it reads: ``build_dataset(cfg, root, split)`` and ``collate_fn(model_cfg)`` (centerline frames,
lane-segment frames for ``model.task = "lanesegment"``, map-element frames or clips for ``"vectormap"``).

Training (`hgeo.train.loop`) builds it from the run's config, `hgeo.train.checkpoint.load_model`
from the config stored in a checkpoint; tests pass a stand-in factory with the same signature.
"""

from __future__ import annotations

from pathlib import Path

from hgeo.data import OpenLaneDataset, collate
from hgeo.data.segment_batch import collate_segments
from hgeo.data.segment_dataset import LaneSegmentDataset
from hgeo.data.vector_batch import collate_vectors
from hgeo.data.vector_dataset import VectorMapDataset
from hgeo.models import Criterion, HungarianMatcher, TopoModel
from hgeo.models.lanesegment import SegmentModel
from hgeo.models.segment_criterion import SegmentCriterion
from hgeo.models.segment_matcher import SegmentMatcher
from hgeo.models.segmenter_backbone import SegmenterBackbone
from hgeo.models.vector_criterion import VectorCriterion
from hgeo.models.vector_matcher import VectorMatcher
from hgeo.models.vectormap import VectorMapModel
from hgeo.segmenter.checkpoint import SegCheckpointError, load


def build_model(model_cfg):
    """(model, criterion, loss weights) of the real model: ``TopoModel``, ``SegmentModel`` for
    ``model.task = "lanesegment"`` or ``VectorMapModel`` for ``"vectormap"``."""
    if model_cfg.task == "vectormap":
        model = VectorMapModel(model_cfg, backbone=_backbone(model_cfg))
        return model, VectorCriterion(VectorMatcher(model_cfg), model_cfg), model_cfg.loss_weights
    if model_cfg.task == "lanesegment":
        model = SegmentModel(model_cfg, backbone=_backbone(model_cfg))
        return model, SegmentCriterion(SegmentMatcher(model_cfg), model_cfg), model_cfg.loss_weights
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


def build_dataset(cfg, root, split: str, **kwargs):
    """The dataset of ``split`` that the run config ``cfg``'s model reads: ``OpenLaneDataset`` or, for
    ``model.task = "lanesegment"``, ``LaneSegmentDataset``, for ``"vectormap"`` ``VectorMapDataset`` (clips of
    ``model.vectormap.frames_per_sample`` frames unless ``kwargs`` give ``clip``). ``kwargs`` go to the dataset."""
    if cfg.model.task == "vectormap":
        kwargs.setdefault("clip", cfg.model.vectormap.frames_per_sample)
        return VectorMapDataset(root, split, cfg.data, num_points=cfg.model.num_points, **kwargs)
    if cfg.model.task == "lanesegment":
        return LaneSegmentDataset(root, split, cfg.data, **kwargs)
    return OpenLaneDataset(root, split, cfg.data, **kwargs)


def collate_fn(model_cfg):
    """The collate function of ``build_dataset``'s samples for the model config ``model_cfg``
    (``ModelConfig``; None, a model without one: centerline batches): ``collate``, ``collate_segments`` or
    ``collate_vectors``."""
    task = getattr(model_cfg, "task", "centerline")
    return {"lanesegment": collate_segments, "vectormap": collate_vectors}.get(task, collate)

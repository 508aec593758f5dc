"""Frozen configuration of the data pipeline: image size, road-structure prior, IPM grid.

``DataConfig`` is one table of ``hgeo.train.config.Config`` (``[data]`` with a ``[data.prior]`` sub-table),
read by ``hgeo.config.build``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from hgeo.dataformat import BEV_RANGE, CATEGORY_SOURCES, PRIOR_CLASSES

PRIOR_SOURCES = ("gt", "noisy", "none", "learned")
#: the prior categories a learned segmenter predicts (``hgeo.segmenter.config.SEG_CLASSES[:4]``)
LEARNED_CLASSES = PRIOR_CLASSES
PRIOR_CONTROLS = ("none", "zero", "shuffle")


@dataclass(frozen=True)
class PriorConfig:
    """``[data.prior]``: the perspective road maps and their degradation.

    Attributes:
        source: ``gt`` (one-hot maps from the rendered semantic images), ``noisy`` (the same,
            degraded by a seeded segmenter model: ``hgeo.data.priors.degrade``), ``none`` (zeros) or
            ``learned`` (the maps a trained segmenter, ``segmenter``, predicts from the camera images:
            ``hgeo.segmenter``; needs no semantic images).
        classes: road-structure categories, keys of ``CATEGORY_SOURCES``; C = len(classes).
        target_miou: ``noisy`` only: the degradation strength is set so that the perspective maps'
            mean IoU against ``gt`` lands near this value (1.0 = no degradation).
        seed: ``noisy`` only: base seed; each frame/camera derives its own from it and the token,
            so a frame's noisy prior is the same in every epoch and every worker.
        cache: read ``{split}/{seg}/prior/{key}/{ts}.npz`` (written by ``hgeo experiment prepare``) or
            ``{split}/{seg}/prior/{ts}.npz`` (written by ``hgeo prior``) when it exists and matches this
            config; otherwise compute on the fly.
        control: the prior-control ablation: ``none`` (the frame's own prior), ``zero`` (an all-zero
            prior, GAL still on) or ``shuffle`` (another frame's prior: ``OpenLaneDataset.control_index``).
        segmenter: ``learned`` only: path of the segmenter checkpoint (``hgeo segmenter train``'s
            ``last.pt``); its sha256 is part of the prior cache key.
    """

    source: str = "noisy"
    classes: tuple[str, ...] = PRIOR_CLASSES
    target_miou: float = 0.6
    seed: int = 0
    cache: bool = True
    control: str = "none"
    segmenter: str = ""

    def __post_init__(self):
        if self.control not in PRIOR_CONTROLS:
            raise ValueError(f"prior.control must be one of {PRIOR_CONTROLS}, got {self.control!r}")
        if self.source not in PRIOR_SOURCES:
            raise ValueError(f"prior.source must be one of {PRIOR_SOURCES}, got {self.source!r}")
        object.__setattr__(self, "classes", tuple(self.classes))
        bad = [c for c in self.classes if c not in CATEGORY_SOURCES]
        if bad or not self.classes:
            raise ValueError(f"prior.classes must be a non-empty subset of {tuple(CATEGORY_SOURCES)}, got {self.classes!r}")
        if self.source == "learned":
            if not self.segmenter:
                raise ValueError("prior.source = 'learned' needs prior.segmenter, the path of a segmenter "
                                 "checkpoint (hgeo segmenter train --out SEG: SEG/last.pt)")
            bad = [c for c in self.classes if c not in LEARNED_CLASSES]
            if bad:
                raise ValueError(f"prior.source = 'learned' predicts the classes {LEARNED_CLASSES}, not {bad[0]!r}")
        if not 0.0 < self.target_miou <= 1.0:
            raise ValueError(f"prior.target_miou must be in (0, 1], got {self.target_miou}")


@dataclass(frozen=True)
class DataConfig:
    """``[data]``: what the dataset produces.

    Attributes:
        image_size: (width, height) the six images are resized to; K is scaled to match.
        bev_size: (H, W) BEV cells; H along x (row 0 = front), W along y (column 0 = left).
        bev_range: (x_half, y_half) metres: the grid covers x in [-x_half, x_half], y in [-y_half, y_half].
        ipm_range: (x_half, y_half) metres: IPM evidence is zeroed for |x| > x_half or |y| > y_half.
        z0: height of the flat ground plane in the ego frame, metres.
        ipm_supersample: IPM samples ``s x s`` points per BEV cell and keeps the maximum (``hgeo.data.ipm.ipm``).
        ipm_foot_classes: prior categories that stand up from the ground (kerbs): IPM keeps their
            evidence only near their foot (``hgeo.data.ipm.foot_mask``); ``[]`` projects every class as paint.
        ipm_foot_radius: metres around the foot of a raised class (its foot pixels on the ground) within
            which its evidence is kept (``hgeo.data.ipm.foot_mask``). 0.13 m, one 0.128 m bin of the
            supersampled grid: of 0.05 / 0.13 / 0.2 / 0.25 / 0.3 / 0.4 m it scored best over the
            flat and graded presets (``benchmarks/ipm_prior.py``; docs/hgeo_design.md).
        max_lanes / max_te: instances kept per frame (extra ones are dropped with a warning-free cut).
        normalize: ImageNet mean/std normalisation of the images.
        prior: the road-structure prior (``PriorConfig``).
        cameras: the camera views, in the model's order, the front camera first (traffic-element
            boxes are in its pixels): subset_B's six ``CAM_*`` or subset_A's seven ``ring_*``.
            ``[]`` (the default) takes them from the dataset's first frame JSON
            (``hgeo.dataformat.frame_cameras``); ``hgeo train`` stores the list it used in the run's
            config, and ``model.num_cams`` follows its length.
        subset: the ``data_dict_{subset}`` index to read; ``""`` (the default): the one subset whose
            index files the dataset folder holds (the release puts subset_A and subset_B side by side).
    """

    image_size: tuple[int, int] = (320, 180)
    bev_size: tuple[int, int] = (200, 100)
    bev_range: tuple[float, float] = BEV_RANGE
    ipm_range: tuple[float, float] = (30.0, 15.0)
    z0: float = 0.0
    ipm_supersample: int = 4
    ipm_foot_classes: tuple[str, ...] = ("road_boundary",)
    ipm_foot_radius: float = 0.13
    max_lanes: int = 200
    max_te: int = 50
    normalize: bool = True
    prior: PriorConfig = field(default_factory=PriorConfig)
    cameras: tuple[str, ...] = ()
    subset: str = ""

    def __post_init__(self):
        object.__setattr__(self, "cameras", tuple(self.cameras))
        bad = [c for c in self.cameras if not c or "/" in c or "\\" in c or c in (".", "..")]
        if bad or len(set(self.cameras)) != len(self.cameras):
            raise ValueError(f"data.cameras must be distinct camera names of the frame JSON's sensor table, "
                             f"got {list(self.cameras)!r}")
        if "/" in self.subset or "\\" in self.subset or self.subset in (".", ".."):
            raise ValueError(f"data.subset must be a subset name such as 'subset_A', got {self.subset!r}")
        for name in ("image_size", "bev_size", "bev_range", "ipm_range"):
            v = tuple(getattr(self, name))
            if len(v) != 2 or any(x <= 0 for x in v):
                raise ValueError(f"data.{name} must be two positive numbers, got {v!r}")
            object.__setattr__(self, name, v)
        object.__setattr__(self, "ipm_foot_classes", tuple(self.ipm_foot_classes))
        bad = [c for c in self.ipm_foot_classes if c not in CATEGORY_SOURCES]
        if bad:
            raise ValueError(f"data.ipm_foot_classes must name prior categories {tuple(CATEGORY_SOURCES)}, got {bad[0]!r}")
        if not self.ipm_foot_radius > 0:
            raise ValueError(f"data.ipm_foot_radius must be > 0 metres, got {self.ipm_foot_radius!r}")

    @property
    def cell_size(self) -> tuple[float, float]:
        """(dx, dy) metres per BEV cell."""
        return 2 * self.bev_range[0] / self.bev_size[0], 2 * self.bev_range[1] / self.bev_size[1]


__all__ = ["CATEGORY_SOURCES", "LEARNED_CLASSES", "DataConfig", "PriorConfig"]

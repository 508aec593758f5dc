"""Frozen model configuration (``ModelConfig``) with nested ``GALConfig``, ``GCLConfig``,
``MatcherCosts`` and ``LossWeights``.

Defaults are small enough to train on 2 CPU cores (64-dim features, BEV encoder grid 50 x 25,
2 BEV layers, 3 decoder layers, Q = 32 lane queries, Qt = 8 traffic-element queries). The
prior BEV (``Batch.prior_bev``, ``data.bev_size`` = 200 x 100 by default) is read at its own
resolution by GAL. Each default that follows the HGeo-TopoMap paper or TopoLogic, and each switch
that departs from it, is listed in docs/hgeo_design.md ("Fidelity").
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Any

from hgeo.dataformat import BEV_RANGE, PRIOR_CLASSES


@dataclass(frozen=True)
class GALConfig:
    """Geometric adaptive learning (GAL): prior-masked attention from the lane queries to the
    occupied cells of the road-structure prior.

    Attributes:
        enabled: switch (ablation).
        layers: GAL runs after each of these decoder layers (1-based, 1..decoder_layers; one GAL
            module each); that layer's heads and topology are computed from the GAL-updated queries.
        attention: ``masked`` (the paper: additive bias ``-D_m / k``) or ``global`` (no distance bias).
        occupancy_threshold: a cell is occupied when its largest class evidence exceeds this (the
            fused prior is a sum over cameras; bilinear edges of a marking stay below 0.5).
        max_occupied: 0 (default): every occupied cell is kept (padded per batch, ``valid`` mask), as
            the paper. > 0: a cap for memory; when it binds, the highest-evidence cells are kept, a
            warning gives the fraction dropped and ``GAL.last_dropped_fraction`` records it.
        k: scale of the bias ``-D_m / k``, **metres** (D_m is in metres). 10.24 m is the paper's
            k = 0.1 on coordinates normalised by the 102.4 m x range.
        detach_points: D_m uses detached current points (the mask guides, it is not trained through).
    """

    enabled: bool = True
    layers: tuple[int, ...] = (1,)
    attention: str = "masked"
    occupancy_threshold: float = 0.5
    max_occupied: int = 0
    k: float = 10.24
    detach_points: bool = True

    def __post_init__(self) -> None:
        object.__setattr__(self, "layers", tuple(int(x) for x in self.layers))
        if self.attention not in ("masked", "global"):
            raise ValueError(f"gal.attention must be 'masked' or 'global', got {self.attention!r}")
        if not self.k > 0 or self.max_occupied < 0:
            raise ValueError(f"gal.k must be > 0 metres and gal.max_occupied >= 0, got {self.k}, {self.max_occupied}")
        if len(set(self.layers)) != len(self.layers) or (self.enabled and not self.layers):
            raise ValueError(f"gal.layers must be distinct decoder layers, got {list(self.layers)}")


@dataclass(frozen=True)
class GCLConfig:
    """Geometry-aware decoding (GAD) and geometric consistency learning (the group InfoNCE).

    Attributes:
        gad: ``P_c = CenRegHead(Q) + P_r``, ``P_I = InsRegHead(Q) + P_c``, ``Q' = Q + Sinpos(P_c)``.
        contrastive: the InfoNCE term ``gcl`` (needs the projection head).
        proj_dim: D of ``gcl_embed``.
        temperature: InfoNCE temperature; 1.0 is the paper's equation (no temperature).
        score_threshold: t_s, positives/negatives need sigmoid(lane_logit) > t_s.
        curvature_threshold: a GT lane is curved when its total absolute turning angle (rad) exceeds this.
        orientation_split_deg: straight lanes are split into two heading clusters only when the two
            2-means centres are at least this far apart (degrees of line orientation); else one group.
        kmeans_iters: iterations of the 2-means on the doubled heading angle.
        groups: ``geometry`` (the paper: curved / two straight orientations) or ``random`` (the
            ablation: the GT lanes' groups permuted at random, the same group sizes).
        unmatched: the group of a query not matched to GT (the paper is silent): ``nearest_gt`` (the
            group of the nearest GT lane) or ``own_geometry`` (its own predicted shape: curved, or the
            straight GT group of nearest orientation).
    """

    gad: bool = True
    contrastive: bool = True
    proj_dim: int = 32
    temperature: float = 1.0
    score_threshold: float = 0.3
    curvature_threshold: float = 0.26
    orientation_split_deg: float = 30.0
    kmeans_iters: int = 10
    groups: str = "geometry"
    unmatched: str = "nearest_gt"

    def __post_init__(self) -> None:
        if self.groups not in ("geometry", "random"):
            raise ValueError(f"gcl.groups must be 'geometry' or 'random', got {self.groups!r}")
        if self.unmatched not in ("nearest_gt", "own_geometry"):
            raise ValueError(f"gcl.unmatched must be 'nearest_gt' or 'own_geometry', got {self.unmatched!r}")
        if not self.temperature > 0:
            raise ValueError(f"gcl.temperature must be > 0, got {self.temperature}")


@dataclass(frozen=True)
class MatcherCosts:
    """Hungarian matching cost weights (lane points L1 in normalised BEV coordinates). ``segment_cls`` /
    ``segment_pts``: the lane-segment model's (its category's focal cost; the L1 over the centerline
    and both boundaries). ``vm_cls`` / ``vm_pts``: the vector-map model's (its class's focal cost; the
    smallest point L1 over the element's equivalent point orders, ``hgeo.models.vector_matcher``)."""

    lane_cls: float = 1.5
    lane_pts: float = 5.0
    te_cls: float = 1.0
    te_l1: float = 5.0
    te_giou: float = 2.0
    segment_cls: float = 1.5
    segment_pts: float = 5.0
    vm_cls: float = 2.0
    vm_pts: float = 5.0


#: the lane-segment categories of the devkit's lane-segment task, in logit order
SEGMENT_CATEGORIES = ("lane_segment", "ped_crossing")
#: left / right laneline types of ``-ls.json``
LINE_TYPES = ("none", "solid", "dashed")
#: points of every curve of a lane segment (``-ls.json``: arc-length resampled)
SEGMENT_POINTS = 10


@dataclass(frozen=True)
class LaneSegmentConfig:
    """The lane-segment model (``ModelConfig.task = "lanesegment"``, LaneSegNet).

    Attributes:
        boundary_points: indices of the points of each boundary that the lane attention samples
            around (LaneSegNet: 0, 3, 6, 9 of both boundaries, 8 reference points; heads-to-regions:
            each attention head takes its share of them).
        geometric_topology: TopoLogic's geometric term (centerline end-to-start distance) fused with the
            similarity into the predicted TOP_lsls adjacency; off: the similarity alone.
        gcn: the fused adjacency drives a lane GCN before every decoder layer after the first.
    """

    boundary_points: tuple[int, ...] = (0, 3, 6, 9)
    geometric_topology: bool = True
    gcn: bool = True

    def __post_init__(self) -> None:
        object.__setattr__(self, "boundary_points", tuple(int(i) for i in self.boundary_points))
        bad = [i for i in self.boundary_points if not 0 <= i < SEGMENT_POINTS]
        if bad or not self.boundary_points:
            raise ValueError(f"lanesegment.boundary_points must be indices 0..{SEGMENT_POINTS - 1}, "
                             f"got {list(self.boundary_points)}")


@dataclass(frozen=True)
class VectorMapConfig:
    """The vector-map model (``ModelConfig.task = "vectormap"``, StreamMapNet on the shared decoder core).

    Attributes:
        streaming: StreamMapNet's streaming memory. The previous frame's BEV features, warped into the
            current ego frame by the ego motion of the frame poses, are fused with the current ones
            (a convolutional GRU), and the previous frame's ``memory_queries`` highest-scoring queries
            are propagated (their points moved by the ego motion, their content updated with it).
            Training samples are clips of ``clip_frames`` consecutive frames of a segment; evaluation
            runs each segment's frames in order, the memory carried from frame to frame.
        clip_frames: consecutive frames per training sample with ``streaming`` (>= 2; without it every
            sample is one frame).
        memory_queries: propagated queries (they take the first query slots of the next frame).
    """

    @property
    def frames_per_sample(self) -> int:
        """Frames of one training sample: ``clip_frames`` with ``streaming``, else 1."""
        return self.clip_frames if self.streaming else 1

    streaming: bool = False
    clip_frames: int = 2
    memory_queries: int = 8

    def __post_init__(self) -> None:
        if self.clip_frames < 2:
            raise ValueError(f"vectormap.clip_frames must be >= 2 (consecutive frames per streaming training sample), "
                             f"got {self.clip_frames}")
        if self.memory_queries < 1:
            raise ValueError(f"vectormap.memory_queries must be >= 1, got {self.memory_queries}")


@dataclass(frozen=True)
class LossWeights:
    """Weights applied by ``hgeo.models.criterion.total_loss`` (the only place).

    The paper's overall loss is ``L = L_det + L_l + L_topo + alpha * L_c + beta * L_gcl``: ``alpha``
    weighs the centre loss (loss key ``center``) and ``beta`` the group InfoNCE (loss key ``gcl``),
    named after the equation (its text calls the GCL weight alpha too). ``aux`` multiplies the
    ``lane_cls`` / ``lane_pts`` / ``topo_ll`` / ``topo_lt`` weights for the ``aux{k}_*`` losses of the
    earlier decoder layers. TopoLogic weighs both topology losses 5 (``configs/base.toml``). ``bev_seg``
weighs the auxiliary BEV centerline loss (only when ``ModelConfig.bev_seg`` is on). ``o2m`` multiplies
    the ``lane_cls`` / ``lane_pts`` weights for the one-to-many branch's ``o2m_*`` losses, ``dn`` for the
    denoising queries' ``dn_*`` losses. ``ls_*`` weigh the lane-segment model's losses of the same names
    (``hgeo.models.segment_criterion``); ``aux`` multiplies them for its earlier layers too. ``vm_*``
    weigh the vector-map model's losses of the same names (``hgeo.models.vector_criterion``), ``aux``
    its earlier layers' too.
    """

    lane_cls: float = 1.5
    lane_pts: float = 5.0
    te_cls: float = 1.0
    te_l1: float = 5.0
    te_giou: float = 2.0
    topo_ll: float = 1.0
    topo_lt: float = 1.0
    alpha: float = 1.0
    beta: float = 0.1
    aux: float = 1.0
    bev_seg: float = 1.0
    o2m: float = 1.0
    dn: float = 1.0
    ls_category: float = 1.5
    ls_centerline: float = 5.0
    ls_boundary: float = 5.0
    ls_line_type: float = 0.1
    ls_topology: float = 1.0
    vm_cls: float = 2.0
    vm_pts: float = 5.0


@dataclass(frozen=True)
class OneToManyConfig:
    """The one-to-many branch (MapTRv2, H-DETR): extra lane queries, training only.

    Attributes:
        queries: extra queries (0: off). They share the decoder layers with the one-to-one queries,
            cannot attend to them (block-diagonal self-attention) and are dropped at inference.
        repeats: each GT lane is repeated this many times for their Hungarian matching, so up to
            ``repeats`` queries learn every lane (dense positive supervision).
    """

    queries: int = 0
    repeats: int = 4

    def __post_init__(self) -> None:
        if self.queries < 0 or self.repeats < 1:
            raise ValueError(f"one_to_many.queries must be >= 0 and repeats >= 1, got {self.queries}, {self.repeats}")


@dataclass(frozen=True)
class DenoiseConfig:
    """Polyline denoising queries (``hgeo.models.denoising``), training only; needs ``decoder = "refine"``.

    Attributes:
        groups: noised copies of every GT lane per step (0: off); each copy is a query group of its own.
        shift: uniform shift of a copy, metres in x and y, in ``[-shift, shift]``.
        scale: uniform scale of a copy about its centre, ``1 +- scale``.
        jitter: Gaussian per-point noise, metres (standard deviation).
        flip: fraction of copies labelled "no lane" (class target background, no point loss).
    """

    groups: int = 0
    shift: float = 2.0
    scale: float = 0.2
    jitter: float = 0.3
    flip: float = 0.25

    def __post_init__(self) -> None:
        if self.groups < 0 or self.shift < 0 or not 0 <= self.scale < 1 or self.jitter < 0 or not 0 <= self.flip < 1:
            raise ValueError(f"denoise: groups >= 0, shift >= 0, 0 <= scale < 1, jitter >= 0, 0 <= flip < 1 required, "
                             f"got {self.groups}, {self.shift}, {self.scale}, {self.jitter}, {self.flip}")


@dataclass(frozen=True)
class BackboneConfig:
    """Where the image backbone's weights come from.

    Attributes:
        init: ``""`` (the default): the small ResNet-style ``Backbone`` (``backbone_channels``), randomly
            initialised. ``"segmenter:PATH"``: the perspective segmenter's UNet at PATH (a checkpoint of
            ``hgeo segmenter train``) becomes the image encoder (``hgeo.models.segmenter_backbone``); its
            stride-4 decoder features and class probabilities, through a trainable 1x1 projection.
        frozen: keep the segmenter's weights fixed (BatchNorm in eval mode). Needs ``init = "segmenter:..."``.
        cache: with ``frozen``, keep each camera image's frozen features in memory (keyed by the frame token,
            the camera and a fingerprint of the image), so a repeated frame runs only the projection, the BEV
            encoder and the decoder.
    """

    init: str = ""
    frozen: bool = False
    cache: bool = True

    def __post_init__(self) -> None:
        if self.init and not (self.init.startswith("segmenter:") and len(self.init) > len("segmenter:")):
            raise ValueError(f"backbone.init must be '' or 'segmenter:PATH', got {self.init!r}")
        if self.frozen and not self.init:
            raise ValueError("backbone.frozen = true needs backbone.init = 'segmenter:PATH' (a random backbone "
                             "cannot be frozen)")

    @property
    def segmenter_path(self) -> str:
        """PATH of ``init = "segmenter:PATH"``, or ``""``."""
        return self.init[len("segmenter:"):] if self.init.startswith("segmenter:") else ""


#: the values of ``ModelConfig.bev_input``
BEV_INPUTS = ("cameras", "prior", "cameras+prior")
#: the values of ``ModelConfig.decoder`` and ``ModelConfig.query_init``
DECODERS = ("topologic", "refine")
#: the values of ``ModelConfig.task``
TASKS = ("centerline", "lanesegment", "vectormap")
QUERY_INITS = ("learned", "bev_topk")


def _grid_of(data: Any) -> tuple[tuple[float, float], tuple[float, float], int]:
    """((x_lo, x_hi), (y_lo, y_hi), C) of a ``DataConfig`` (``DataConfig()``'s when None: the BEV crop
    and the prior classes of the dataset format)."""
    X, Y = (float(v) for v in (data.bev_range if data is not None else BEV_RANGE))
    return (-X, X), (-Y, Y), len(data.prior.classes if data is not None else PRIOR_CLASSES)


@dataclass(frozen=True)
class ModelConfig:
    """TopoModel hyper-parameters. Coordinates: ego metres.

    The BEV grid is defined once, in ``[data]`` (``DataConfig.bev_range``, ``bev_size``,
    ``prior.classes``): ``bev_x_range``, ``bev_y_range`` and ``prior_channels`` are derived from it
    by ``resolved`` (``hgeo.train.config.Config`` calls it); a config that sets them to other values is
    rejected. Left unset (None) outside a ``Config``, they are ``DataConfig()``'s. ``bev_h`` x
    ``bev_w`` is the BEV encoder's own (coarser) feature grid over that same range. ``z_range``
    normalises heights.

    Attributes (besides the sizes):
        cross_attention: the lane decoder's cross-attention to the BEV features: ``deformable``
            (the paper's Eq. 9 ``CrossAttn(Q', F_bev, P_r)``, as TopoLogic / Deformable DETR: learned
            offsets around the reference point and the lane's previous points, ``grid_sample``) or
            ``global`` (multi-head attention over every BEV cell).
        deform_points: sampling points per head and reference point of the deformable attention.
        bev_seg: an auxiliary head on the BEV encoder's features predicts which BEV cells a GT
            centerline crosses (loss ``bev_seg``, sigmoid focal; ``hgeo.models.bev_targets``): dense
            supervision of the BEV encoder. Not in TopoLogic or the paper; off by default.
        bev_neck: residual dilated 3x3 convolution blocks on the BEV features before the decoder
            reads them (``hgeo.models.bev_neck.BEVNeck``), in every ``bev_input`` mode; 0 (the default)
            runs none. They widen what each BEV cell sees (4 blocks: 39 cells), so the sampled
            points of a query carry the lane's context. Not in TopoLogic or the paper.
        backbone: where the image backbone comes from (``BackboneConfig``: random, or a trained
            perspective segmenter, optionally frozen with cached features).
        bev_input: what the lane decoder reads. ``cameras`` (the default, the paper): the BEV encoder's
            features of the camera images. ``prior``: an embedding of the road-structure prior
            ``prior_bev`` alone (``hgeo.models.bev_encoder.PriorEmbedding``; the BEV encoder is not run):
            with the oracle ``gt`` prior this is a perception upper bound that measures the decoder by
            itself. ``cameras+prior``: their sum (early fusion of the prior, beside or instead of GAL).
            Not in TopoLogic or the paper. The traffic-element head reads the front camera in every mode.
        decoder: the lane decoder's reference scheme. ``topologic`` (TopoLogic, the paper's baseline):
            one reference point per query, every point an offset around it, deformable attention around
            it and the previous layer's first, middle and last points. ``refine`` (LaneSegNet, MapTR,
            StreamMapNet): every one of the K points is a reference, the deformable attention samples
            around all of them, and each layer predicts offsets (in inverse-sigmoid space) to the
            previous layer's detached points; the query position embeds the reference points.
            At layer 1 every point sits on the query's one learned reference (identical init).
        query_init: where the first references come from. ``learned``: one learned point per query.
            ``bev_topk`` (Deformable DETR two-stage, DINO mixed query selection): the top-k cells of
            the dense BEV centerline heatmap (needs ``bev_seg = true``, which trains it), after a 3x3
            max-pool suppression; the content queries stay learned, plus a projection of the BEV
            feature at the seed cell.
        query_init_after: with ``bev_topk``, the training steps during which the queries keep their
            learned references while the heatmap trains from the dense loss; seeding starts at this
            step (``TopoModel.seeding``, a buffer saved with every checkpoint, so a model trained past
            the warm-up seeds when it is evaluated). 0 (the default): seeded from the first step.
        one_to_many: the training-only one-to-many branch (``OneToManyConfig``).
        denoise: the training-only polyline denoising queries (``DenoiseConfig``).
        task: ``centerline`` (``TopoModel``: centerlines, traffic elements, TOP_ll / TOP_lt) or
            ``lanesegment`` (``hgeo.models.lanesegment.SegmentModel``, LaneSegNet: lane segments and
            pedestrian crossings, TOP_lsls; ``lanesegment`` holds its settings). The lane-segment model
            needs ``decoder = "refine"`` and ``num_points = 10``, and has no traffic-element head.
        lanesegment: the lane-segment model's settings (``LaneSegmentConfig``).
        vectormap: the vector-map model's settings (``VectorMapConfig``); ``task = "vectormap"``
            (``hgeo.models.vectormap.VectorMapModel``, StreamMapNet: divider, road-boundary and
            pedestrian-crossing polylines of ``num_points`` points) needs ``decoder = "refine"`` and has
            neither GCL nor a traffic-element head.
        lane_quality: the lane classification target of a matched query. 0 (the default, TopoLogic
            and the paper): 1. > 0: the lane's localisation quality ``exp(-d / lane_quality)``, with d
            the mean distance in metres between its points and its GT's (detached), learned with a
            quality focal loss (``hgeo.models.criterion.quality_focal``; GFL, VarifocalNet), so the
            confidence ranks lanes by how close they lie. Unmatched queries keep the target 0. Not in
            TopoLogic or the paper.
        lane_rescore: the weight W of the BEV centerline heatmap in the confidence of a lane at
            inference (needs ``bev_seg = true``). 0 (the default, TopoLogic and the paper): the
            confidence is ``sigmoid(lane_logits)``. In (0, 1]: ``sigmoid(lane_logits)^(1 - W) *
            heat^W``, with heat the mean of ``sigmoid(bev_seg)`` sampled bilinearly at the lane's
            points (``TopoModel``'s ``lane_heat``): a lane lying off every centerline the dense head
            sees is ranked down. Training and its losses are unchanged. Not in TopoLogic or the paper.
        num_cams: camera views the model takes (one learned embedding each): 6 for subset_B, 7 for
            subset_A. None (the default) follows ``len(data.cameras)`` (``resolved``), and 6
            (``views``) where no camera list is known.
    """

    embed_dim: int = 64
    num_heads: int = 4
    ffn_dim: int = 128
    dropout: float = 0.0
    backbone_channels: tuple[int, ...] = (16, 32, 64, 128)
    backbone: BackboneConfig = field(default_factory=BackboneConfig)
    bev_h: int = 50
    bev_w: int = 25
    bev_layers: int = 2
    pillar_heights: tuple[float, ...] = (-1.5, -0.5, 0.5, 1.5)
    sca_points: int = 2
    decoder_layers: int = 3
    decoder: str = "topologic"
    task: str = "centerline"
    lanesegment: LaneSegmentConfig = field(default_factory=LaneSegmentConfig)
    vectormap: VectorMapConfig = field(default_factory=VectorMapConfig)
    query_init: str = "learned"
    query_init_after: int = 0
    one_to_many: OneToManyConfig = field(default_factory=OneToManyConfig)
    denoise: DenoiseConfig = field(default_factory=DenoiseConfig)
    cross_attention: str = "deformable"
    bev_seg: bool = False
    bev_neck: int = 0
    bev_input: str = "cameras"
    deform_points: int = 4
    num_queries: int = 32
    num_points: int = 11
    num_te_queries: int = 8
    te_layers: int = 2
    num_te_classes: int = 13
    num_cams: int | None = None
    prior_channels: int | None = None
    bev_x_range: tuple[float, float] | None = None
    bev_y_range: tuple[float, float] | None = None
    z_range: tuple[float, float] = (-4.0, 4.0)
    focal_alpha: float = 0.25
    focal_gamma: float = 2.0
    lane_quality: float = 0.0
    lane_rescore: float = 0.0
    gal: GALConfig = field(default_factory=GALConfig)
    gcl: GCLConfig = field(default_factory=GCLConfig)
    matcher: MatcherCosts = field(default_factory=MatcherCosts)
    loss_weights: LossWeights = field(default_factory=LossWeights)

    def __post_init__(self) -> None:
        for name in ("backbone_channels", "pillar_heights", "bev_x_range", "bev_y_range", "z_range"):
            if getattr(self, name) is not None:
                object.__setattr__(self, name, tuple(getattr(self, name)))
        x, y, c = _grid_of(None)  # DataConfig()'s grid for the fields left unset (not a dataclass field)
        object.__setattr__(self, "_grid", (self.bev_x_range or x, self.bev_y_range or y,
                                           self.prior_channels if self.prior_channels is not None else c))
        if self.embed_dim % self.num_heads:
            raise ValueError(f"embed_dim {self.embed_dim} not divisible by num_heads {self.num_heads}")
        bad = [x for x in self.gal.layers if not 1 <= x <= self.decoder_layers]
        if bad:
            raise ValueError(f"gal.layers must be in 1..{self.decoder_layers}, got {list(self.gal.layers)}")
        if self.cross_attention not in ("deformable", "global"):
            raise ValueError(f"cross_attention must be 'deformable' or 'global', got {self.cross_attention!r}")
        if self.decoder not in DECODERS:
            raise ValueError(f"decoder must be one of {', '.join(repr(v) for v in DECODERS)}, got {self.decoder!r}")
        if self.task not in TASKS:
            raise ValueError(f"task must be one of {', '.join(repr(v) for v in TASKS)}, got {self.task!r}")
        if self.task == "lanesegment":
            self._check_lanesegment()
        if self.task == "vectormap":
            self._check_vectormap()
        if self.query_init not in QUERY_INITS:
            raise ValueError(f"query_init must be one of {', '.join(repr(v) for v in QUERY_INITS)}, got {self.query_init!r}")
        if self.query_init_after < 0 or (self.query_init_after and self.query_init != "bev_topk"):
            raise ValueError(f"query_init_after is the warm-up of query_init = 'bev_topk' (steps >= 0), got "
                             f"{self.query_init_after} with query_init = {self.query_init!r}")
        if self.query_init == "bev_topk" and not self.bev_seg:
            raise ValueError("query_init = 'bev_topk' seeds the queries from the BEV centerline heatmap: set bev_seg = true")
        if self.query_init == "bev_topk" and self.num_queries > self.bev_h * self.bev_w:
            raise ValueError(f"query_init = 'bev_topk' needs num_queries <= bev_h * bev_w, got {self.num_queries} > "
                             f"{self.bev_h * self.bev_w}")
        if self.denoise.groups and self.decoder != "refine":
            raise ValueError("denoise.groups > 0 needs decoder = 'refine' (the noised lanes are per-point references)")
        if self.bev_input not in BEV_INPUTS:
            raise ValueError(f"bev_input must be one of {', '.join(repr(v) for v in BEV_INPUTS)}, got {self.bev_input!r}")
        if self.num_points < 2 or self.decoder_layers < 1 or self.bev_layers < 0 or self.deform_points < 1:
            raise ValueError("num_points >= 2, decoder_layers >= 1, bev_layers >= 0, deform_points >= 1 required")
        if not self.lane_quality >= 0.0:
            raise ValueError(f"lane_quality must be >= 0 metres (0: binary targets), got {self.lane_quality}")
        if not 0.0 <= self.lane_rescore <= 1.0:
            raise ValueError(f"lane_rescore must be in [0, 1] (the heatmap's weight in the lane confidence), got "
                             f"{self.lane_rescore}")
        if self.lane_rescore and not self.bev_seg:
            raise ValueError("lane_rescore > 0 scores the lanes with the BEV centerline heatmap: set bev_seg = true")
        if self.bev_neck < 0:
            raise ValueError(f"bev_neck must be >= 0 (residual blocks), got {self.bev_neck}")

    def _check_lanesegment(self) -> None:
        if self.decoder != "refine" or self.num_points != SEGMENT_POINTS:
            raise ValueError(f"task = 'lanesegment' needs decoder = 'refine' and num_points = {SEGMENT_POINTS} (the "
                             f"-ls.json curves), got decoder = {self.decoder!r}, num_points = {self.num_points}")
        unsupported = [k for k, on in (("one_to_many.queries", self.one_to_many.queries), ("denoise.groups",
                       self.denoise.groups), ("bev_seg", self.bev_seg), ("query_init = 'bev_topk'",
                       self.query_init != "learned")) if on]
        if unsupported:
            raise ValueError(f"task = 'lanesegment' does not support {unsupported[0]}")
        n_refs = 2 * len(self.lanesegment.boundary_points)
        if n_refs % self.num_heads and self.num_heads % n_refs:
            raise ValueError(f"lanesegment.boundary_points gives {n_refs} reference points: num_heads ({self.num_heads}) "
                             "and that count must divide one another (heads-to-regions)")

    def _check_vectormap(self) -> None:
        unsupported = [k for k, on in (("decoder = 'topologic'", self.decoder != "refine"), ("one_to_many.queries",
                       self.one_to_many.queries), ("denoise.groups", self.denoise.groups), ("bev_seg", self.bev_seg),
                       ("query_init = 'bev_topk'", self.query_init != "learned"), ("gcl.gad", self.gcl.gad),
                       ("gcl.contrastive", self.gcl.contrastive)) if on]
        if unsupported:
            raise ValueError(f"task = 'vectormap' does not support {unsupported[0]} (it needs decoder = 'refine')")
        if self.vectormap.memory_queries > self.num_queries:
            raise ValueError(f"vectormap.memory_queries ({self.vectormap.memory_queries}) must be <= num_queries "
                             f"({self.num_queries})")

    @property
    def x_range(self) -> tuple[float, float]:
        """(x_lo, x_hi) metres of the BEV grid."""
        return self._grid[0]

    @property
    def y_range(self) -> tuple[float, float]:
        """(y_lo, y_hi) metres of the BEV grid."""
        return self._grid[1]

    @property
    def num_prior_channels(self) -> int:
        """C of the prior: ``len(data.prior.classes)``."""
        return self._grid[2]

    @property
    def views(self) -> int:
        """Camera views of the model: ``num_cams``, 6 when unset."""
        return 6 if self.num_cams is None else self.num_cams

    def resolved(self, data: Any) -> ModelConfig:
        """This config with the BEV grid and the prior's channel count taken from ``data`` (a
        ``DataConfig``).

        Raises:
            ValueError: a value set here that disagrees with ``data``, naming both keys.
        """
        x, y, c = _grid_of(data)
        for name, mine, theirs, key in (("bev_x_range", self.bev_x_range, x, "data.bev_range"),
                                        ("bev_y_range", self.bev_y_range, y, "data.bev_range"),
                                        ("prior_channels", self.prior_channels, c, "len(data.prior.classes)")):
            if mine is None:
                continue
            same = tuple(float(v) for v in mine) == theirs if isinstance(theirs, tuple) else mine == theirs
            if not same:
                raise ValueError(f"model.{name} = {mine!r} disagrees with {key} (which gives {theirs!r}): the BEV grid is "
                                 f"defined once, in [data]; remove model.{name}")
        cams = len(getattr(data, "cameras", ()) or ())
        if self.num_cams is not None and self.num_cams < 1:
            raise ValueError(f"model.num_cams must be a positive number of cameras, got {self.num_cams}")
        if cams and self.num_cams is not None and self.num_cams != cams:
            raise ValueError(f"model.num_cams = {self.num_cams} disagrees with data.cameras ({cams} cameras): "
                             "the model takes the cameras [data] lists; remove model.num_cams")
        num_cams = self.num_cams if self.num_cams is not None else (cams or None)
        return replace(self, bev_x_range=x, bev_y_range=y, prior_channels=c, num_cams=num_cams)


def tiny_config(**overrides: Any) -> ModelConfig:
    """A very small config for unit tests (fast on CPU)."""
    base: dict[str, Any] = {
        "embed_dim": 32, "num_heads": 2, "ffn_dim": 64, "backbone_channels": (8, 16, 32, 32), "bev_h": 10,
        "bev_w": 6, "bev_layers": 1, "pillar_heights": (0.0, 1.0), "sca_points": 1, "decoder_layers": 2,
        "num_queries": 8, "num_te_queries": 4, "te_layers": 1, "gal": GALConfig(),
        "gcl": GCLConfig(proj_dim=16),
    }
    base.update(overrides)
    return ModelConfig(**base)

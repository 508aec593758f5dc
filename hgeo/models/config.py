"""Frozen model configuration (``ModelConfig``) with nested ``GALConfig``, ``GCLConfig``,
``MatcherCosts`` and ``LossWeights``.

Defaults are small enough to train on 2 CPU cores (64-dim features, BEV encoder grid 50 x 25,
2 BEV layers, 3 decoder layers, Q = 32 lane queries, Qt = 8 traffic-element queries). The
prior BEV (``Batch.prior_bev``, 200 x 100 by default) is read at its own resolution by GAL.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field, fields
from typing import Any


@dataclass(frozen=True)
class GALConfig:
    """Geometry-prior attention layer.

    enabled: switch (ablation).
    layer: GAL runs after this decoder layer (1-based, 1..decoder_layers); the next decoder layer
        (or, after the last layer, the final heads) sees the GAL-updated queries.
    num_occupied: N_o, occupied prior cells kept per sample (highest evidence first).
    occupancy_threshold: a cell is occupied when its max class evidence exceeds this.
    k: temperature of the additive attention bias ``-D_m / k``.
    distance_unit: unit of D_m: ``"normalized"`` (u, v in [0, 1], the default) or ``"meters"``.
    detach_points: D_m uses detached current points (the mask guides, it is not trained through).
    """

    enabled: bool = True
    layer: int = 1
    num_occupied: int = 256
    occupancy_threshold: float = 0.5
    k: float = 0.1
    distance_unit: str = "normalized"
    detach_points: bool = True


@dataclass(frozen=True)
class GCLConfig:
    """Geometry-aware decoding (GAD) and group contrastive learning.

    gad: ``P_c = CenRegHead(Q) + P_r``, ``P_I = InsRegHead(Q) + P_c``, ``Q' = Q + Sinpos(P_c)``.
    contrastive: the InfoNCE term ``gcl`` (needs the projection head; always built).
    proj_dim: D of ``gcl_embed``.
    temperature: InfoNCE temperature.
    score_threshold: t_s, positives/negatives need sigmoid(lane_logit) > t_s.
    curvature_threshold: a GT lane is curved when its total absolute turning angle (rad) exceeds this.
    orientation_split_deg: straight lanes are split into two heading clusters only when the two
        2-means centres are at least this far apart (degrees of line orientation); else one group.
    kmeans_iters: iterations of the 2-means on the doubled heading angle.
    """

    gad: bool = True
    contrastive: bool = True
    proj_dim: int = 32
    temperature: float = 0.1
    score_threshold: float = 0.3
    curvature_threshold: float = 0.26
    orientation_split_deg: float = 30.0
    kmeans_iters: int = 10


@dataclass(frozen=True)
class MatcherCosts:
    """Hungarian matching cost weights (lane points L1 in normalised BEV coordinates)."""

    lane_cls: float = 1.5
    lane_pts: float = 5.0
    te_cls: float = 1.0
    te_l1: float = 5.0
    te_giou: float = 2.0


@dataclass(frozen=True)
class LossWeights:
    """Weights applied by ``hgeo.models.criterion.total_loss`` (the only place).

    ``center`` is alpha (L_c), ``gcl`` is beta (L_gcl); ``aux`` multiplies the lane_cls /
    lane_pts weights for the ``aux{k}_*`` losses.
    """

    lane_cls: float = 1.5
    lane_pts: float = 5.0
    te_cls: float = 1.0
    te_l1: float = 5.0
    te_giou: float = 2.0
    topo_ll: float = 1.0
    topo_lt: float = 1.0
    center: float = 1.0
    gcl: float = 0.1
    aux: float = 1.0


_NESTED = {"gal": GALConfig, "gcl": GCLConfig, "matcher": MatcherCosts, "loss_weights": LossWeights}


@dataclass(frozen=True)
class ModelConfig:
    """TopoModel hyper-parameters. Coordinates: ego metres; BEV range from ``bev_x_range`` /
    ``bev_y_range`` (must match the data config), ``z_range`` normalises heights."""

    embed_dim: int = 64
    num_heads: int = 4
    ffn_dim: int = 128
    dropout: float = 0.0
    backbone_channels: tuple[int, ...] = (16, 32, 64, 128)
    bev_h: int = 50
    bev_w: int = 25
    bev_layers: int = 2
    pillar_heights: tuple[float, ...] = (-1.5, -0.5, 0.5, 1.5)
    sca_points: int = 2
    decoder_layers: int = 3
    num_queries: int = 32
    num_points: int = 11
    num_te_queries: int = 8
    te_layers: int = 2
    num_te_classes: int = 13
    num_cams: int = 6
    prior_channels: int = 4
    bev_x_range: tuple[float, float] = (-51.2, 51.2)
    bev_y_range: tuple[float, float] = (-25.6, 25.6)
    z_range: tuple[float, float] = (-4.0, 4.0)
    focal_alpha: float = 0.25
    focal_gamma: float = 2.0
    gal: GALConfig = field(default_factory=GALConfig)
    gcl: GCLConfig = field(default_factory=GCLConfig)
    matcher: MatcherCosts = field(default_factory=MatcherCosts)
    loss_weights: LossWeights = field(default_factory=LossWeights)

    def __post_init__(self) -> None:
        for name in ("backbone_channels", "pillar_heights", "bev_x_range", "bev_y_range", "z_range"):
            object.__setattr__(self, name, tuple(getattr(self, name)))
        for name, cls in _NESTED.items():
            value = getattr(self, name)
            if isinstance(value, dict):
                object.__setattr__(self, name, cls(**value))
        if self.embed_dim % self.num_heads:
            raise ValueError(f"embed_dim {self.embed_dim} not divisible by num_heads {self.num_heads}")
        if not 1 <= self.gal.layer <= self.decoder_layers:
            raise ValueError(f"gal.layer must be in 1..{self.decoder_layers}, got {self.gal.layer}")
        if self.gal.distance_unit not in ("normalized", "meters"):
            raise ValueError(f"gal.distance_unit must be 'normalized' or 'meters', got {self.gal.distance_unit!r}")
        if self.num_points < 2 or self.decoder_layers < 1 or self.bev_layers < 0:
            raise ValueError("num_points >= 2, decoder_layers >= 1, bev_layers >= 0 required")

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> ModelConfig:
        """Build from a (possibly nested) dict; unknown keys raise ``ValueError``."""
        known = {f.name for f in fields(cls)}
        bad = set(d) - known
        if bad:
            raise ValueError(f"unknown model config keys: {sorted(bad)}")
        kw = dict(d)
        for name, sub in _NESTED.items():
            if name in kw and isinstance(kw[name], dict):
                sub_known = {f.name for f in fields(sub)}
                sub_bad = set(kw[name]) - sub_known
                if sub_bad:
                    raise ValueError(f"unknown model.{name} keys: {sorted(sub_bad)}")
                kw[name] = sub(**kw[name])
        return cls(**kw)


def tiny_config(**overrides: Any) -> ModelConfig:
    """A very small config for unit tests (fast on CPU)."""
    base: dict[str, Any] = {
        "embed_dim": 32, "num_heads": 2, "ffn_dim": 64, "backbone_channels": (8, 16, 32, 32), "bev_h": 10,
        "bev_w": 6, "bev_layers": 1, "pillar_heights": (0.0, 1.0), "sca_points": 1, "decoder_layers": 2,
        "num_queries": 8, "num_te_queries": 4, "te_layers": 1, "gal": GALConfig(num_occupied=32),
        "gcl": GCLConfig(proj_dim=16),
    }
    base.update(overrides)
    return ModelConfig(**base)

"""The lane-segment model (LaneSegNet on the shared decoder core), ``ModelConfig.task = "lanesegment"``.

Each query predicts a lane segment in the official ``-ls.json`` form: a centerline of 10 points and
its left and right boundaries (``left = c + o``, ``right = c - o`` with a per-point offset ``o`` in
metres, LaneSegNet's parametrisation), left and right line types (none, solid, dashed) and a category
(lane segment or pedestrian crossing: sigmoid logits, one per ``SEGMENT_CATEGORIES``).

The decoder is ``hgeo.models.decoder_core.run_layers`` with per-point references: the centerline's
10 points of the previous layer, detached, are the references of the next layer's offsets; at layer 1
every point sits on the query's one learned reference (identical init). The cross-attention is
LaneSegNet's lane attention: deformable attention, heads-to-regions, around the previous layer's
boundary points ``lanesegment.boundary_points`` of the left and then the right boundary (at layer 1,
the initial reference repeated). The query position embeds the centerline references (and GAD's
centre P_c when ``gcl.gad``: the centerline is then ``P_I`` of ``GADHeads`` on top of the previous
shape). GAL runs after the layers of ``gal.layers`` on the centerline points, as for centerlines.
Topology (TOP_lsls): TopoLogic's per-layer similarity, optionally fused with its geometric term
(``lanesegment.geometric_topology``), and a lane GCN on the fused adjacency between the layers.
"""

from __future__ import annotations

from typing import Any

import torch
from torch import nn

from .backbone import Backbone
from .bev_encoder import BEVEncoder, PriorEmbedding, camera_bev
from .bev_neck import build_neck
from .config import LINE_TYPES, SEGMENT_CATEGORIES, ModelConfig
from .coords import to_meters, to_normalized
from .decoder_core import REF_EPS, bev_deformable, decoder_layers, identical_init, refine_points, run_layers
from .gal import GAL
from .gcl import GADHeads, ProjectionHead
from .positional import SinePosEmbed
from .topology import LaneGCN, LaneSimilarity, TopologyFusion

Outputs = dict[str, Any]


def _field(batch: Any, name: str):
    return batch[name] if isinstance(batch, dict) else getattr(batch, name)


def _mlp(i: int, o: int) -> nn.Sequential:
    return nn.Sequential(nn.Linear(i, i), nn.ReLU(inplace=True), nn.Linear(i, o))


class SegmentHeads(nn.Module):
    """The heads of one decoder layer: category logits, centerline offsets (or GAD), boundary offsets
    (metres) and the two line types."""

    def __init__(self, cfg: ModelConfig) -> None:
        super().__init__()
        D, K = cfg.embed_dim, cfg.num_points
        self.cls = nn.Linear(D, len(SEGMENT_CATEGORIES))
        nn.init.constant_(self.cls.bias, -2.0)
        self.gad = GADHeads(D, K) if cfg.gcl.gad else None
        self.reg = None if cfg.gcl.gad else _mlp(D, K * 3)
        self.offset = _mlp(D, K * 3)
        self.left_type = nn.Linear(D, len(LINE_TYPES))
        self.right_type = nn.Linear(D, len(LINE_TYPES))

    def forward(self, q: torch.Tensor, refs: torch.Tensor, p_c: torch.Tensor | None) -> dict:
        """q (B, Q, D), refs (B, Q, K, 3) the previous centerline, p_c (B, Q, 3) or None -> the layer's
        ``logits (B, Q, 2)``, ``points (B, Q, K, 3)`` normalised centerline, ``offset (B, Q, K, 3)`` metres,
        ``left_type`` / ``right_type (B, Q, 3)`` logits (and ``center``, P_c, with GAD)."""
        B, Q, _ = q.shape
        K = refs.shape[2]
        out = {"logits": self.cls(q), "offset": self.offset(q).view(B, Q, K, 3),
               "left_type": self.left_type(q), "right_type": self.right_type(q)}
        if self.gad is not None:
            out["points"] = self.gad.instance(q, p_c, refs - refs.mean(2, keepdim=True))
            out["center"] = p_c
        else:
            out["points"] = refine_points(self.reg(q).view(B, Q, K, 3), refs)
        return out


class SegmentDecoder(nn.Module):
    """``forward(bev (B, N, D), bev_pos (1, N, D), prior_bev (B, C, H, W) or None)`` -> (per-layer dicts,
    final queries (B, Q, D)). Each dict: ``SegmentHeads``' outputs plus ``sim (B, Q, Q)`` similarity
    logits and ``topology (B, Q, Q)`` the predicted TOP_lsls logits."""

    def __init__(self, cfg: ModelConfig) -> None:
        super().__init__()
        self.cfg = cfg
        D, Q, K, L = cfg.embed_dim, cfg.num_queries, cfg.num_points, cfg.decoder_layers
        self.query = nn.Parameter(torch.randn(Q, D) * 0.02)
        ref = torch.zeros(Q, 3)
        ref[:, :2].uniform_(-1.5, 1.5)  # logits of the initial reference (u, v); w = 0.5 (z = mid of z_range)
        self.ref = nn.Parameter(ref)
        idx = torch.tensor(cfg.lanesegment.boundary_points)
        self.register_buffer("boundary_idx", idx, persistent=False)
        self.layers = decoder_layers(D, cfg.num_heads, cfg.ffn_dim, cfg.dropout, L, cfg.cross_attention,
                                     bev_deformable(D, cfg.num_heads, 2 * len(idx), cfg.deform_points,
                                                    (cfg.bev_h, cfg.bev_w), regions=True))
        self.heads = nn.ModuleList(SegmentHeads(cfg) for _ in range(L))
        self.point_pos = SinePosEmbed(2 * K, D, num_feats=16)
        if cfg.gcl.gad:
            self.center_pos = SinePosEmbed(3, D)
        self.similarity = nn.ModuleList(LaneSimilarity(D) for _ in range(L))
        self.fusion = TopologyFusion() if cfg.lanesegment.geometric_topology else None
        self.gcn = nn.ModuleList(LaneGCN(D) for _ in range(L - 1)) if cfg.lanesegment.gcn else None
        self.gal = nn.ModuleDict({str(x): GAL(cfg) for x in cfg.gal.layers}) if cfg.gal.enabled else None

    def forward(self, bev: torch.Tensor, bev_pos: torch.Tensor, prior_bev: torch.Tensor | None
                ) -> tuple[list[dict], torch.Tensor]:
        B = bev.shape[0]
        q = self.query[None].expand(B, -1, -1)
        p_r = torch.sigmoid(self.ref)[None].expand(B, -1, -1)
        refs = identical_init(p_r, self.cfg.num_points)
        steps = _SegmentSteps(self, p_r, refs[:, :, self.boundary_idx.repeat(2), :2])
        return run_layers(self.layers, steps, q, bev, bev_pos, refs=refs, gal=self.gal, prior_bev=prior_bev)


class _SegmentSteps:
    """``SegmentDecoder``'s parts of the shared loop (``hgeo.models.decoder_core.DecoderSteps``)."""

    def __init__(self, dec: SegmentDecoder, p_r: torch.Tensor, boundary_refs: torch.Tensor) -> None:
        self.dec, self.p_r, self.boundary_refs = dec, p_r, boundary_refs
        self.A = self.p_c = None

    def enter(self, l: int, q: torch.Tensor) -> torch.Tensor:
        if self.A is None or self.dec.gcn is None:
            return q
        return self.dec.gcn[l - 1](q, self.A)

    def position(self, l: int, q: torch.Tensor, refs: torch.Tensor | None):
        dec = self.dec
        q_pos = dec.point_pos(refs[..., :2].flatten(-2))
        self.p_c = None
        if dec.cfg.gcl.gad:
            self.p_c = dec.heads[l].gad.center(q, self.p_r)
            q_pos = q_pos + dec.center_pos(self.p_c)
        return q_pos, self.boundary_refs

    def heads(self, l: int, q: torch.Tensor, refs: torch.Tensor | None) -> dict:
        return self.dec.heads[l](q, refs, self.p_c)

    def leave(self, l: int, q: torch.Tensor, pred: dict) -> dict:
        dec, cfg = self.dec, self.dec.cfg
        centre = to_meters(pred["points"], cfg)
        off = pred["offset"][:, :, dec.boundary_idx]
        c = centre[:, :, dec.boundary_idx]
        boundary = torch.cat([c + off, c - off], 2).detach()  # left, then right
        self.boundary_refs = to_normalized(boundary[..., :2], cfg).clamp(REF_EPS, 1 - REF_EPS)
        self.p_r = (self.p_c if self.p_c is not None else pred["points"].mean(2)).detach().clamp(REF_EPS, 1 - REF_EPS)
        pred["sim"] = dec.similarity[l](q)
        if dec.fusion is not None:
            pred["topology"], self.A = dec.fusion(pred["sim"], centre)
        else:
            pred["topology"], self.A = pred["sim"], torch.sigmoid(pred["sim"].detach())
        return pred


class SegmentModel(nn.Module):
    """``forward(batch) -> Outputs``: backbone -> BEV encoder (as ``TopoModel``) -> ``SegmentDecoder``.
    Reads only ``images``, ``intrinsics``, ``ego_SE3_cam``, ``prior_bev`` (GAL, or ``bev_input``) and
    ``tokens`` when present. Outputs (metres, ego frame):

    - ``segment_logits (B, Q, 2)`` sigmoid logits of the categories (``SEGMENT_CATEGORIES``),
    - ``segment_points (B, Q, 3, 10, 3)``: centerline, left and right boundary,
    - ``left_type_logits`` / ``right_type_logits (B, Q, 3)`` (``LINE_TYPES``),
    - ``topology_lsls (B, Q, Q)`` the predicted lane-segment topology logits, ``topology_lsls_sim``
      the similarity logits (supervised),
    - ``aux``: the same per earlier layer (``segment_logits``, ``segment_points``, the type logits,
      ``topology_lsls_sim``),
    - ``center_points (B, Q, 3)`` with ``gcl.gad``; ``gcl_embed (B, Q, proj_dim)`` with ``gcl.contrastive``.
    """

    def __init__(self, cfg: ModelConfig, backbone: nn.Module | None = None) -> None:
        super().__init__()
        if cfg.task != "lanesegment":
            raise ValueError(f"SegmentModel needs model.task = 'lanesegment', got {cfg.task!r}")
        self.cfg = cfg
        self.backbone = backbone if backbone is not None else Backbone(cfg.backbone_channels, cfg.embed_dim)
        self.bev_encoder = BEVEncoder(cfg)
        self.prior_embed = PriorEmbedding(cfg) if cfg.bev_input != "cameras" else None
        self.bev_neck = build_neck(cfg)
        self.decoder = SegmentDecoder(cfg)
        self.projection = ProjectionHead(cfg.embed_dim, cfg.gcl.proj_dim) if cfg.gcl.contrastive else None

    def _layer(self, d: dict) -> Outputs:
        centre = to_meters(d["points"], self.cfg)
        return {"segment_logits": d["logits"],
                "segment_points": torch.stack([centre, centre + d["offset"], centre - d["offset"]], 2),
                "left_type_logits": d["left_type"], "right_type_logits": d["right_type"],
                "topology_lsls_sim": d["sim"]}

    def forward(self, batch: Any) -> Outputs:
        bev = camera_bev(self.backbone, self.bev_encoder, self.prior_embed, self.cfg, batch, self.bev_neck)
        prior = _field(batch, "prior_bev") if self.cfg.gal.enabled else None
        layers, q = self.decoder(bev, self.bev_encoder.pos[None], prior)
        last = layers[-1]
        out: Outputs = self._layer(last) | {"topology_lsls": last["topology"],
                                            "aux": [self._layer(d) for d in layers[:-1]]}
        if "center" in last:
            out["center_points"] = to_meters(last["center"], self.cfg)
        if self.projection is not None:
            out["gcl_embed"] = self.projection(q)
        return out


__all__ = ["SegmentDecoder", "SegmentHeads", "SegmentModel"]

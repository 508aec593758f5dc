"""TopoModel: backbone + FPN-lite -> BEV encoder -> lane decoder (GAD, GAL, topology) + TE head."""

from __future__ import annotations

from typing import Any

import torch
from torch import nn

from .backbone import Backbone
from .bev_encoder import BEVEncoder, PriorEmbedding
from .bev_neck import build_neck
from .config import ModelConfig
from .coords import to_meters
from .decoder import LaneDecoder, topk_seeds
from .denoising import DenoisingQueries
from .gcl import ProjectionHead
from .heads import TEHead
from .inputs import batch_field

Outputs = dict[str, Any]


def lane_heat(bev_seg: torch.Tensor, points: torch.Tensor) -> torch.Tensor:
    """The mean of the BEV centerline heatmap along each lane.

    Args:
        bev_seg: (B, h, w) logits; row 0 is the front, column 0 the left (``coords.bev_cell_uv``).
        points: (B, Q, K, 2 or 3) normalised (u, v[, w]).

    Returns:
        (B, Q) the mean over the K points of ``sigmoid(bev_seg)`` sampled bilinearly (0 outside the grid).

    Raises:
        ValueError: the batch sizes differ, or the points are not (B, Q, K, 2 or 3).
    """
    if bev_seg.dim() != 3 or points.dim() != 4 or points.shape[-1] not in (2, 3) or points.shape[0] != bev_seg.shape[0]:
        raise ValueError(f"lane_heat: bev_seg (B, h, w) and points (B, Q, K, 2|3), got {tuple(bev_seg.shape)} "
                         f"and {tuple(points.shape)}")
    u, v = points[..., 0], points[..., 1]
    grid = torch.stack((1.0 - 2.0 * v, 1.0 - 2.0 * u), dim=-1).to(bev_seg.dtype)  # (x: columns, y: rows)
    heat = nn.functional.grid_sample(bev_seg.sigmoid()[:, None], grid, align_corners=False, padding_mode="zeros")
    return heat[:, 0].mean(-1)


def rescore(conf, heat, weight: float):
    """``conf^(1 - weight) * heat^weight``: the lane confidence of ``ModelConfig.lane_rescore``, for
    tensors or arrays of one shape (confidences and ``lane_heat``, both in [0, 1])."""
    return conf ** (1.0 - weight) * heat ** weight


class TopoModel(nn.Module):
    """``forward(batch) -> Outputs`` (docs/hgeo_design.md). Reads only ``images (B, 6, 3, H, W)``,
    ``intrinsics (B, 6, 3, 3)``, ``ego_SE3_cam (B, 6, 4, 4)`` and ``prior_bev (B, C, Hp, Wp)`` (only when
    GAL is on or ``bev_input`` reads it), and ``tokens`` when present (the keys of a caching backbone's memo). Outputs:

    - ``lane_logits (B, Q)``, ``lane_points (B, Q, 11, 3)`` metres (ego),
    - ``te_logits (B, Qt, 14)`` (no-object last), ``te_boxes (B, Qt, 4)`` normalised cxcywh,
    - ``topology_ll (B, Q, Q)`` fused lane-lane logits (the prediction: similarity and geometry,
      TopoLogic), ``topology_ll_sim (B, Q, Q)`` the similarity logits (supervised),
      ``topology_lt (B, Q, Qt)`` lane-TE logits,
    - ``aux``: list (L - 1) of ``{"lane_logits", "lane_points", "topology_ll_sim", "topology_lt"}`` of
      the earlier layers (metres),
    - ``center_points (B, Q, 3)`` metres (P_c of the last layer) when ``gcl.gad``,
    - ``gcl_embed (B, Q, proj_dim)`` L2-normalised when ``gcl.contrastive``,
    - ``bev_seg (B, bev_h, bev_w)`` logits of the BEV centerline map when ``bev_seg`` (with
      ``query_init = "bev_topk"`` its top-k cells seed the queries once ``seeding`` is on:
      ``start_seeding``), and ``lane_heat (B, Q)`` in [0, 1]: its sigmoid at each lane's points,
      averaged (``lane_heat``; detached),
    - ``lane_scores (B, Q)`` the lanes' confidences, ``sigmoid(lane_logits)^(1 - W) * lane_heat^W``,
      in eval mode when ``lane_rescore = W > 0`` (without it the confidence is ``sigmoid(lane_logits)``),
    - ``o2m_logits (B, Qo)``, ``o2m_points (B, Qo, 11, 3)`` metres (also in each ``aux`` entry): the
      one-to-many branch, in training mode only,
    - ``dn_logits (B, Nd)``, ``dn_points (B, Nd, 11, 3)`` metres (also in ``aux``) and ``denoise`` (the
      queries given): the denoising queries' reconstructions, when ``denoise`` is given.
    """

    def __init__(self, cfg: ModelConfig, backbone: nn.Module | None = None) -> None:
        """``backbone``: an image encoder to use instead of ``Backbone(cfg.backbone_channels)`` (e.g. a
        ``SegmenterBackbone``, built by ``hgeo.train.factory.build_model`` for ``backbone.init``)."""
        super().__init__()
        self.cfg = cfg
        self.backbone = backbone if backbone is not None else Backbone(cfg.backbone_channels, cfg.embed_dim)
        self.bev_encoder = BEVEncoder(cfg)  # its grid positions are the decoder's in every bev_input mode
        self.prior_embed = PriorEmbedding(cfg) if cfg.bev_input != "cameras" else None
        self.bev_neck = build_neck(cfg)
        self.decoder = LaneDecoder(cfg)
        self.te_head = TEHead(cfg)
        self.projection = ProjectionHead(cfg.embed_dim, cfg.gcl.proj_dim) if cfg.gcl.contrastive else None
        self.bev_seg_head = nn.Linear(cfg.embed_dim, 1) if cfg.bev_seg else None
        if cfg.query_init_after:  # off until the training loop reaches the warm-up's end (`start_seeding`)
            self.register_buffer("seeding", torch.tensor(False))

    def start_seeding(self, step: int) -> None:
        """Seed the queries from the BEV heatmap from now on when ``step`` (the steps trained so far) has
        reached ``query_init_after``; the training loop calls it before each step."""
        if self.cfg.query_init_after and step >= self.cfg.query_init_after:
            self.seeding.fill_(True)

    def forward(self, batch: Any, denoise: DenoisingQueries | None = None) -> Outputs:
        """``denoise``: the training step's noised GT lanes (``hgeo.models.denoising.noised_lanes``) or None;
        the forward never reads targets itself."""
        images = batch_field(batch, "images")
        B, C, _, H, W = images.shape
        tokens = batch.get("tokens") if isinstance(batch, dict) else getattr(batch, "tokens", None)
        keys = None if tokens is None else [(tuple(t), c) for t in tokens for c in range(C)]
        feats = self.backbone(images.flatten(0, 1), keys)
        feats = feats.view(B, C, *feats.shape[1:])
        bev = None
        if self.cfg.bev_input != "prior":
            bev = self.bev_encoder(feats, batch_field(batch, "intrinsics"), batch_field(batch, "ego_SE3_cam"), (H, W))
        if self.prior_embed is not None:
            emb = self.prior_embed(batch_field(batch, "prior_bev"))
            bev = emb if bev is None else bev + emb
        if self.bev_neck is not None:
            bev = self.bev_neck(bev)
        prior = batch_field(batch, "prior_bev") if self.cfg.gal.enabled else None
        te_logits, te_boxes, te_q = self.te_head(feats[:, 0])
        bev_seg = self.bev_seg_head(bev).view(B, self.cfg.bev_h, self.cfg.bev_w) if self.bev_seg_head is not None else None
        seeding = self.cfg.query_init == "bev_topk" and bool(getattr(self, "seeding", True))
        seeds = topk_seeds(bev_seg, self.cfg.num_queries) if seeding else None
        layers, q = self.decoder(bev, self.bev_encoder.pos[None], prior, te_q, seeds, denoise)
        last = layers[-1]
        out: Outputs = {
            "lane_logits": last["logits"],
            "lane_points": to_meters(last["points"], self.cfg),
            "te_logits": te_logits,
            "te_boxes": te_boxes,
            "topology_ll": last["topology"],
            "topology_ll_sim": last["sim"],
            "topology_lt": last["lt"],
            "aux": [{"lane_logits": d["logits"], "lane_points": to_meters(d["points"], self.cfg),
                     "topology_ll_sim": d["sim"], "topology_lt": d["lt"]} for d in layers[:-1]],
        }
        if "center" in last:
            out["center_points"] = to_meters(last["center"], self.cfg)
        if self.projection is not None:
            out["gcl_embed"] = self.projection(q)
        if bev_seg is not None:
            out["bev_seg"] = bev_seg
            out["lane_heat"] = lane_heat(bev_seg.detach(), last["points"].detach())
            w = self.cfg.lane_rescore
            if w > 0 and not self.training:
                out["lane_scores"] = rescore(out["lane_logits"].sigmoid(), out["lane_heat"], w)
        if "o2m_logits" in last and self.training:  # the one-to-many branch is training only
            out["o2m_logits"], out["o2m_points"] = last["o2m_logits"], to_meters(last["o2m_points"], self.cfg)
            for a, d in zip(out["aux"], layers[:-1]):
                a["o2m_logits"], a["o2m_points"] = d["o2m_logits"], to_meters(d["o2m_points"], self.cfg)
        if denoise is not None:
            out["dn_logits"], out["dn_points"] = last["dn_logits"], to_meters(last["dn_points"], self.cfg)
            out["denoise"] = denoise
            for a, d in zip(out["aux"], layers[:-1]):
                a["dn_logits"], a["dn_points"] = d["dn_logits"], to_meters(d["dn_points"], self.cfg)
        return out

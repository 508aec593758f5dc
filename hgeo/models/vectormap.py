"""The vector-map model (StreamMapNet on the shared decoder core), ``ModelConfig.task = "vectormap"``.

Each query predicts one map element: a polyline of ``num_points`` points and a class (divider, road
boundary, pedestrian crossing: sigmoid logits, one per ``hgeo.data.vectors.VECTOR_CLASSES``).

The decoder is ``hgeo.models.decoder_core.run_layers`` with per-point references (StreamMapNet,
MapTR): every point of the previous layer, detached, is a reference of the next layer's offsets, and
the deformable cross-attention samples around all of them; at layer 1 every point sits on the query's
one learned reference (identical init). The query position embeds the reference points. GAL runs
after the layers of ``gal.layers`` on the element's points (its distance mask is the smallest
distance from any of them), with the prior's road-structure classes, which are the classes the model
predicts.

With ``vectormap.streaming`` the frames of a sample (a clip, ``hgeo.data.vector_batch``) run in order
and each passes its memory to the next (``hgeo.models.stream_memory``): the BEV features, fused with
the previous frame's warped by the ego motion, and the previous frame's best queries, propagated into
the first query slots. The memory is detached (no gradient across frames). ``forward`` also takes
and returns the memory, so that an evaluation carries it from one call to the next over a segment's
frames; a memory of another segment is not used.
"""

from __future__ import annotations

from typing import Any

import torch
from torch import nn

from .backbone import Backbone
from .bev_encoder import BEVEncoder, PriorEmbedding, camera_bev
from .bev_neck import build_neck
from .config import ModelConfig
from .coords import to_meters
from .decoder_core import bev_deformable, decoder_layers, identical_init, refine_points, run_layers
from .gal import GAL
from .positional import SinePosEmbed
from .stream_memory import BEVFusion, QueryPropagation, ego_motion, warp_bev

Outputs = dict[str, Any]
NUM_CLASSES = 3  # len(hgeo.data.vectors.VECTOR_CLASSES)


def _field(batch: Any, name: str, default=None):
    return batch.get(name, default) if isinstance(batch, dict) else getattr(batch, name, default)


def _mlp(i: int, o: int) -> nn.Sequential:
    return nn.Sequential(nn.Linear(i, i), nn.ReLU(inplace=True), nn.Linear(i, o))


class VectorHeads(nn.Module):
    """One decoder layer's heads: ``forward(q (B, Q, D), refs (B, Q, P, 3))`` -> ``logits (B, Q, 3)`` and
    ``points (B, Q, P, 3)`` normalised (offsets to ``refs`` in inverse-sigmoid space)."""

    def __init__(self, cfg: ModelConfig) -> None:
        super().__init__()
        self.cls = nn.Linear(cfg.embed_dim, NUM_CLASSES)
        nn.init.constant_(self.cls.bias, -2.0)
        self.reg = _mlp(cfg.embed_dim, cfg.num_points * 3)

    def forward(self, q: torch.Tensor, refs: torch.Tensor) -> dict:
        B, Q, K, _ = refs.shape
        return {"logits": self.cls(q), "points": refine_points(self.reg(q).view(B, Q, K, 3), refs)}


class _VectorSteps:
    """``VectorDecoder``'s parts of the shared loop (``hgeo.models.decoder_core.DecoderSteps``)."""

    def __init__(self, dec: VectorDecoder) -> None:
        self.dec = dec

    def enter(self, l: int, q: torch.Tensor) -> torch.Tensor:
        return q

    def position(self, l: int, q: torch.Tensor, refs: torch.Tensor | None):
        return self.dec.point_pos(refs[..., :2].flatten(-2)), refs[..., :2]

    def heads(self, l: int, q: torch.Tensor, refs: torch.Tensor | None) -> dict:
        return self.dec.heads[l](q, refs)

    def leave(self, l: int, q: torch.Tensor, pred: dict) -> dict:
        return pred


class VectorDecoder(nn.Module):
    """``forward(bev (B, N, D), bev_pos (1, N, D), prior_bev or None, memory (queries (B, k, D), points
    (B, k, P, 3), used (B,) bool) or None)`` -> (per-layer dicts of ``VectorHeads``' outputs, final
    queries (B, Q, D)). Where ``used``, the memory's queries and points take the first k slots."""

    def __init__(self, cfg: ModelConfig) -> None:
        super().__init__()
        self.cfg = cfg
        D, Q, K, L = cfg.embed_dim, cfg.num_queries, cfg.num_points, cfg.decoder_layers
        self.query = nn.Parameter(torch.randn(Q, D) * 0.02)
        ref = torch.zeros(Q, 3)
        ref[:, :2].uniform_(-1.5, 1.5)  # logits of the initial reference (u, v); w = 0.5
        self.ref = nn.Parameter(ref)
        self.layers = decoder_layers(D, cfg.num_heads, cfg.ffn_dim, cfg.dropout, L, cfg.cross_attention,
                                     bev_deformable(D, cfg.num_heads, K, cfg.deform_points, (cfg.bev_h, cfg.bev_w)))
        self.heads = nn.ModuleList(VectorHeads(cfg) for _ in range(L))
        self.point_pos = SinePosEmbed(2 * K, D, num_feats=16)
        self.gal = nn.ModuleDict({str(x): GAL(cfg) for x in cfg.gal.layers}) if cfg.gal.enabled else None

    def forward(self, bev, bev_pos, prior_bev, memory=None):
        B = bev.shape[0]
        q = self.query[None].expand(B, -1, -1)
        refs = identical_init(torch.sigmoid(self.ref)[None].expand(B, -1, -1), self.cfg.num_points)
        if memory is not None:
            mq, mp, used = memory
            k = mq.shape[1]
            u = used[:, None, None]
            q = torch.cat([torch.where(u, mq, q[:, :k]), q[:, k:]], 1)
            refs = torch.cat([torch.where(u[..., None], mp, refs[:, :k]), refs[:, k:]], 1)
        return run_layers(self.layers, _VectorSteps(self), q, bev, bev_pos, refs=refs, gal=self.gal,
                          prior_bev=prior_bev)


class VectorMapModel(nn.Module):
    """``forward(batch, memory=None) -> Outputs``: backbone -> BEV encoder (as ``TopoModel``) -> (streaming
    memory) -> ``VectorDecoder``, frame by frame over each sample's clip. Reads ``images``,
    ``intrinsics``, ``ego_SE3_cam``, ``prior_bev`` (GAL, or ``bev_input``), ``tokens``, ``ego_pose`` and
    ``clip`` (streaming). Outputs, over the batch's B * T frames in its order (metres, ego frame):

    - ``vector_logits (B * T, Q, 3)`` sigmoid logits of ``VECTOR_CLASSES``,
    - ``vector_points (B * T, Q, P, 3)``,
    - ``aux``: the same per earlier decoder layer,
    - ``memory`` (with streaming): the last frame's memory for the next call (a dict; None without).
    """

    def __init__(self, cfg: ModelConfig, backbone: nn.Module | None = None) -> None:
        super().__init__()
        if cfg.task != "vectormap":
            raise ValueError(f"VectorMapModel needs model.task = 'vectormap', got {cfg.task!r}")
        self.cfg = cfg
        self.backbone = backbone if backbone is not None else Backbone(cfg.backbone_channels, cfg.embed_dim)
        self.bev_encoder = BEVEncoder(cfg)
        self.prior_embed = PriorEmbedding(cfg) if cfg.bev_input != "cameras" else None
        self.bev_neck = build_neck(cfg)
        self.decoder = VectorDecoder(cfg)
        stream = cfg.vectormap.streaming
        self.fusion = BEVFusion(cfg.embed_dim) if stream else None
        self.propagation = QueryPropagation(cfg) if stream else None

    def _frame(self, bev, prior, pose, segments, memory):
        """One frame of every sample: (its layer dicts, its memory for the next frame)."""
        cfg = self.cfg
        B, _, D = bev.shape
        if self.fusion is not None and memory is not None:
            used = torch.tensor([a == b for a, b in zip(memory["segments"], segments)], device=bev.device)
            motion = ego_motion(memory["pose"], pose)
            grid = bev.transpose(1, 2).reshape(B, D, cfg.bev_h, cfg.bev_w)
            warped, valid = warp_bev(memory["bev"], motion, cfg)
            fused = self.fusion(grid, warped, valid * used[:, None, None, None].to(valid.dtype))
            bev = fused.flatten(2).transpose(1, 2)
            queries, points = self.propagation(memory["queries"], memory["scores"], memory["points"], motion)
            mem_in = (queries, points, used)
        else:
            mem_in = None
        layers, q = self.decoder(bev, self.bev_encoder.pos[None], prior, mem_in)
        out_memory = None
        if self.fusion is not None:
            last = layers[-1]
            out_memory = {"bev": bev.detach().transpose(1, 2).reshape(B, D, cfg.bev_h, cfg.bev_w),
                          "queries": q.detach(), "scores": last["logits"].detach().sigmoid().max(-1).values,
                          "points": last["points"].detach(), "pose": pose.detach(), "segments": segments}
        return layers, out_memory

    def forward(self, batch: Any, memory: dict | None = None) -> Outputs:
        cfg = self.cfg
        bev = camera_bev(self.backbone, self.bev_encoder, self.prior_embed, cfg, batch, self.bev_neck)
        M = bev.shape[0]
        T = int(_field(batch, "clip", 1) or 1)
        if M % T:
            raise ValueError(f"a batch of {M} frames is not made of clips of {T} frames")
        B = M // T
        prior_all = _field(batch, "prior_bev") if cfg.gal.enabled else None
        tokens = _field(batch, "tokens") or [("", str(i), "") for i in range(M)]
        pose_all = _field(batch, "ego_pose")
        if self.fusion is not None and pose_all is None:
            raise ValueError("vectormap.streaming needs the frames' ego_pose in the batch")
        frames = []
        for t in range(T):
            idx = torch.arange(B, device=bev.device) * T + t
            prior = prior_all[idx] if prior_all is not None else None
            pose = pose_all[idx] if pose_all is not None else None
            segments = [tuple(tokens[int(i)])[:2] for i in idx]
            layers, memory = self._frame(bev[idx], prior, pose, segments, memory if self.fusion is not None else None)
            frames.append(layers)
        order = torch.arange(M, device=bev.device).view(T, B).t().flatten()  # frame b * T + t is row t * B + b

        def stacked(l: int) -> Outputs:
            logits = torch.cat([f[l]["logits"] for f in frames])[order]
            points = torch.cat([f[l]["points"] for f in frames])[order]
            return {"vector_logits": logits, "vector_points": to_meters(points, cfg)}

        L = cfg.decoder_layers
        return stacked(L - 1) | {"aux": [stacked(l) for l in range(L - 1)], "memory": memory}


__all__ = ["VectorDecoder", "VectorHeads", "VectorMapModel"]

"""DETR-style centerline decoder with per-layer heads, TopoLogic topology, GAD and GAL.

Two reference schemes (``ModelConfig.decoder``): ``topologic`` (below: one reference point per
query) and ``refine`` (per-point references with iterative refinement: the K points of the previous
layer, detached, are the references of the deformable attention and of the next layer's offsets,
``points_l = sigmoid(delta_l + logit(points_{l-1}))``; the query position embeds those points).
Extra query groups ride along: the one-to-many queries (``one_to_many.queries``, training only) sit
after the Q one-to-one queries, and a block-diagonal self-attention mask keeps the groups apart;
the denoising queries (``denoise.groups``, training only: noised GT lanes as first references,
``hgeo.models.denoising``) come last, one group per noised copy. Topology (similarity, GCNs,
lane-TE) runs on the one-to-one queries only.

Per layer l (1..L): [lane GCN with the previous layer's fused adjacency, and lane-TE GCN with its
lane-TE topology] -> [GAD: P_c from the query, query position Sinpos(P_c); otherwise a learned
query position] -> self-attention -> cross-attention to the BEV features (deformable around the
reference point P_r and the previous layer's first, middle and last points, or global:
``cross_attention``) -> FFN -> heads (logit, 11 x 3 points in normalised BEV coordinates) ->
[GAL when l is in ``gal.layers``: GAL reads this layer's points, then the heads are re-run on the
GAL-updated queries, so the layer's logits, points and topology all come from the same queries] ->
lane-lane similarity logits, fused adjacency (``TopologyFusion``) and lane-TE logits.

The layer loop itself (layers, GAL, per-point refinement) is ``hgeo.models.decoder_core.run_layers``,
shared with the lane-segment decoder; ``_CenterlineSteps`` holds this decoder's parts of it.
"""

from __future__ import annotations

import torch
from torch import nn

from .config import ModelConfig
from .coords import bev_cell_uv, to_meters
from .decoder_core import (
    REF_EPS,
    bev_deformable,
    decoder_layers,
    group_mask,
    identical_init,
    refine_points,
    run_layers,
)
from .denoising import DenoisingQueries
from .gal import GAL
from .gcl import GADHeads
from .positional import SinePosEmbed
from .topology import LaneGCN, LaneSimilarity, LaneTEGCN, LaneTETopology, TopologyFusion

N_REFS = 4  # P_r and the previous layer's first, middle and last points


class LaneDecoder(nn.Module):
    def __init__(self, cfg: ModelConfig) -> None:
        super().__init__()
        self.cfg = cfg
        D, Q, K, L = cfg.embed_dim, cfg.num_queries, cfg.num_points, cfg.decoder_layers
        self.refine = cfg.decoder == "refine"
        self.groups = (Q,) + ((cfg.one_to_many.queries,) if cfg.one_to_many.queries else ())
        Qa = sum(self.groups)
        self.query = nn.Parameter(torch.randn(Qa, D) * 0.02)
        ref = torch.zeros(Qa, 3)
        ref[:, :2].uniform_(-1.5, 1.5)  # logits of the initial reference (u, v); w = 0.5 (z = mid of z_range)
        self.ref = nn.Parameter(ref)
        n_refs = K if self.refine else N_REFS
        self.layers = decoder_layers(D, cfg.num_heads, cfg.ffn_dim, cfg.dropout, L, cfg.cross_attention,
                                     bev_deformable(D, cfg.num_heads, n_refs, cfg.deform_points, (cfg.bev_h, cfg.bev_w)))
        self.cls = nn.ModuleList(nn.Linear(D, 1) for _ in range(L))
        for c in self.cls:
            nn.init.constant_(c.bias, -2.0)
        if self.refine:
            self.point_pos = SinePosEmbed(2 * K, D, num_feats=16)  # the query position of the K reference points
        if cfg.gcl.gad:
            self.gad = nn.ModuleList(GADHeads(D, K) for _ in range(L))
            self.center_pos = SinePosEmbed(3, D)
        else:
            if not self.refine:
                self.query_pos = nn.Parameter(torch.randn(Qa, D) * 0.02)
            self.reg = nn.ModuleList(
                nn.Sequential(nn.Linear(D, D), nn.ReLU(inplace=True), nn.Linear(D, K * 3)) for _ in range(L)
            )
        if cfg.denoise.groups:
            self.dn_label = nn.Embedding(2, D)  # content of a denoising query: 0 lane, 1 flipped to "no lane"
        if cfg.query_init == "bev_topk":
            self.seed_content = nn.Linear(D, D)  # BEV feature at the seed cell -> added to the content query
        self.similarity = nn.ModuleList(LaneSimilarity(D) for _ in range(L))
        self.fusion = TopologyFusion()
        self.lt_topology = LaneTETopology(D)
        self.gcn = nn.ModuleList(LaneGCN(D) for _ in range(L - 1))
        self.te_gcn = nn.ModuleList(LaneTEGCN(D) for _ in range(L - 1))
        self.gal = nn.ModuleDict({str(x): GAL(cfg) for x in cfg.gal.layers}) if cfg.gal.enabled else None

    def _heads(self, l: int, q: torch.Tensor, p_r: torch.Tensor, p_c: torch.Tensor | None,
               refs: torch.Tensor | None) -> dict:
        """Logits and points of layer ``l``; ``refs (B, Q, K, 3)`` the previous points (``refine``) or None."""
        B, Q, _ = q.shape
        out = {"logits": self.cls[l](q).squeeze(-1)}
        if p_c is not None:
            shape = None if refs is None else refs - refs.mean(2, keepdim=True)  # the previous shape, re-centred on P_c
            out["points"] = self.gad[l].instance(q, p_c, shape)
            out["center"] = p_c
        else:
            delta = self.reg[l](q).view(B, Q, self.cfg.num_points, 3)
            out["points"] = refine_points(delta, p_r[:, :, None, :] if refs is None else refs)
        return out

    def _refs(self, p_r: torch.Tensor, prev: torch.Tensor | None) -> torch.Tensor:
        """(B, Q, N_REFS, 2) normalised (u, v): P_r and the previous layer's first, middle and last points."""
        if prev is None:
            return p_r[:, :, None, :2].expand(-1, -1, N_REFS, -1)
        K = prev.shape[2]
        return torch.cat([p_r[:, :, None, :2], prev[:, :, [0, K // 2, K - 1], :2]], dim=2)

    def forward(self, bev: torch.Tensor, bev_pos: torch.Tensor, prior_bev: torch.Tensor | None,
                te_q: torch.Tensor, seeds: torch.Tensor | None = None,
                denoise: DenoisingQueries | None = None) -> tuple[list[dict], torch.Tensor]:
        """bev (B, N, D), bev_pos (1, N, D), prior_bev (B, C, H, W), te_q (B, Qt, D), seeds (B, Q, 2)
        normalised (u, v) of the one-to-one queries' first references or None (``query_init``) ->
        (per-layer dicts, final one-to-one queries (B, Q, D)).

        Each dict: ``logits (B, Q)``, ``points (B, Q, K, 3)`` normalised, ``sim (B, Q, Q)`` similarity
        logits, ``topology (B, Q, Q)`` fused logits, ``lt (B, Q, Qt)`` lane-TE logits, and
        ``center (B, Q, 3)`` normalised when GAD is on; with the one-to-many branch also
        ``o2m_logits (B, Qo)`` and ``o2m_points (B, Qo, K, 3)``, and with ``denoise`` (B, Nd queries)
        ``dn_logits (B, Nd)`` and ``dn_points (B, Nd, K, 3)``."""
        B = bev.shape[0]
        Q, K = self.groups[0], self.cfg.num_points
        q = self.query[None].expand(B, -1, -1)
        p_r = torch.sigmoid(self.ref)[None].expand(B, -1, -1)
        if seeds is not None:
            idx = seeds_to_cells(seeds, self.cfg.bev_h, self.cfg.bev_w)  # (B, Q)
            feat = torch.gather(bev, 1, idx[..., None].expand(-1, -1, bev.shape[-1]))
            q = torch.cat([q[:, :Q] + self.seed_content(feat), q[:, Q:]], 1)
            seeded = torch.cat([seeds.detach(), torch.full_like(seeds[..., :1], 0.5)], -1)
            p_r = torch.cat([seeded, p_r[:, Q:]], 1)
        refs = identical_init(p_r, K) if self.refine else None
        groups = self.groups
        if denoise is not None:
            n = denoise.refs.shape[1] // self.cfg.denoise.groups  # the padded GT slots: one group per noised copy
            groups = groups + (n,) * self.cfg.denoise.groups
            q = torch.cat([q, self.dn_label((~denoise.positive).long())], 1)
            dn_refs = denoise.refs.to(refs.dtype)
            refs = torch.cat([refs, dn_refs], 1)
            p_r = torch.cat([p_r, dn_refs.mean(2)], 1)
        steps = _CenterlineSteps(self, p_r, te_q, groups)
        outs, q = run_layers(self.layers, steps, q, bev, bev_pos, refs=refs, mask=group_mask(groups, bev.device),
                             gal=self.gal, prior_bev=prior_bev)
        return outs, q[:, :Q]


class _CenterlineSteps:
    """``LaneDecoder``'s parts of the shared loop (``hgeo.models.decoder_core.DecoderSteps``) for one
    forward pass: the lane and lane-TE GCNs before a layer, GAD's centre and the query position, the
    heads, and after a layer the next single reference P_r, the query groups split off and the topology."""

    def __init__(self, dec: LaneDecoder, p_r: torch.Tensor, te_q: torch.Tensor, groups: tuple[int, ...]) -> None:
        self.dec, self.p_r, self.te_q, self.groups = dec, p_r, te_q, groups
        self.A = self.lt = self.prev = self.p_c = None
        self.Q, self.Qm = dec.groups[0], sum(dec.groups)  # the one-to-one, and with the one-to-many queries

    def enter(self, l: int, q: torch.Tensor) -> torch.Tensor:
        if self.A is None:
            return q
        Q, dec = self.Q, self.dec
        return torch.cat([dec.te_gcn[l - 1](dec.gcn[l - 1](q[:, :Q], self.A), self.te_q, self.lt), q[:, Q:]], 1)

    def position(self, l: int, q: torch.Tensor, refs: torch.Tensor | None):
        dec, cfg = self.dec, self.dec.cfg
        self.p_c = q_pos = None
        if cfg.gcl.gad:
            self.p_c = dec.gad[l].center(q, self.p_r)
            q_pos = dec.center_pos(self.p_c)
        elif not dec.refine:
            q_pos = dec.query_pos[None].expand(q.shape[0], -1, -1)
        if dec.refine:
            point_pos = dec.point_pos(refs[..., :2].flatten(-2))
            return (point_pos if q_pos is None else q_pos + point_pos), refs[..., :2]
        return q_pos, dec._refs(self.p_r, self.prev)

    def heads(self, l: int, q: torch.Tensor, refs: torch.Tensor | None) -> dict:
        return self.dec._heads(l, q, self.p_r, self.p_c, refs)

    def leave(self, l: int, q: torch.Tensor, pred: dict) -> dict:
        dec, Q, Qm = self.dec, self.Q, self.Qm
        self.prev = pred["points"].detach()
        self.p_r = (self.p_c if self.p_c is not None else pred["points"].mean(2)).detach().clamp(REF_EPS, 1 - REF_EPS)
        if len(self.groups) > 1:  # the one-to-one queries first, then the one-to-many group, then denoising
            extra = {}
            if len(dec.groups) > 1:
                extra |= {"o2m_logits": pred["logits"][:, Q:Qm], "o2m_points": pred["points"][:, Q:Qm]}
            if len(self.groups) > len(dec.groups):
                extra |= {"dn_logits": pred["logits"][:, Qm:], "dn_points": pred["points"][:, Qm:]}
            pred = {k: v[:, :Q] for k, v in pred.items()} | extra
        qm = q[:, :Q]
        pred["sim"] = dec.similarity[l](qm)
        pred["topology"], self.A = dec.fusion(pred["sim"], to_meters(pred["points"], dec.cfg))
        pred["lt"] = self.lt = dec.lt_topology(qm, self.te_q)
        return pred


def seeds_to_cells(uv: torch.Tensor, h: int, w: int) -> torch.Tensor:
    """Normalised (u, v) (..., 2) -> row-major index (...) of the BEV cell holding it (``bev_cell_uv``'s
    layout: row 0 the front (u = 1), column 0 the left (v = 1))."""
    row = ((1.0 - uv[..., 0]) * h).floor().long().clamp(0, h - 1)
    col = ((1.0 - uv[..., 1]) * w).floor().long().clamp(0, w - 1)
    return row * w + col


def topk_seeds(heatmap: torch.Tensor, k: int) -> torch.Tensor:
    """The k strongest local maxima (3x3) of a BEV heatmap as normalised (u, v) cell centres.

    Args:
        heatmap: logits of the BEV centerline map.
        k: seeds per sample (<= h * w).

    Returns:
        seeds, detached.

    Shape:
        - heatmap: :math:`(B, h, w)`; output :math:`(B, k, 2)`.
    """
    if heatmap.dim() != 3 or k > heatmap.shape[1] * heatmap.shape[2]:
        raise ValueError(f"heatmap must be (B, h, w) with h * w >= k = {k}, got {tuple(heatmap.shape)}")
    _B, h, w = heatmap.shape
    x = heatmap.detach().float()
    peak = torch.nn.functional.max_pool2d(x[:, None], 3, 1, 1)[:, 0]
    score = torch.where(x >= peak, x, x - 1e4)  # non-maxima rank after every maximum
    idx = score.flatten(1).topk(k, dim=1).indices  # (B, k)
    cells = bev_cell_uv(h, w, device=x.device, dtype=x.dtype).reshape(h * w, 2)
    return cells[idx]

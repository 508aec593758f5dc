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
"""

from __future__ import annotations

import torch
from torch import nn

from .config import ModelConfig
from .coords import bev_cell_uv, inverse_sigmoid, to_meters
from .deformable import BEVDeformableAttention
from .denoising import DenoisingQueries
from .gal import GAL
from .gcl import GADHeads
from .positional import SinePosEmbed
from .topology import LaneGCN, LaneSimilarity, LaneTEGCN, LaneTETopology, TopologyFusion

N_REFS = 4  # P_r and the previous layer's first, middle and last points


class DecoderLayer(nn.Module):
    """Post-norm DETR decoder layer: self-attn, cross-attn, FFN; ``q_pos`` added to the attention queries
    (and to the keys of global attention). With ``deformable`` the cross-attention samples ``mem`` around
    ``refs`` (``BEVDeformableAttention``) instead of attending to every position."""

    def __init__(self, dim: int, heads: int, ffn: int, dropout: float,
                 deformable: BEVDeformableAttention | None = None) -> None:
        super().__init__()
        self.self_attn = nn.MultiheadAttention(dim, heads, dropout=dropout, batch_first=True)
        self.cross_attn = deformable if deformable is not None else nn.MultiheadAttention(
            dim, heads, dropout=dropout, batch_first=True)
        self.deformable = deformable is not None
        self.ffn = nn.Sequential(nn.Linear(dim, ffn), nn.ReLU(inplace=True), nn.Linear(ffn, dim))
        self.n1, self.n2, self.n3 = nn.LayerNorm(dim), nn.LayerNorm(dim), nn.LayerNorm(dim)

    def forward(self, q, q_pos, mem, mem_pos, refs=None, self_mask=None):
        """``self_mask (Lq, Lq)`` bool, True where a query may not attend (query groups), or None."""
        x = q + q_pos
        q = self.n1(q + self.self_attn(x, x, q, attn_mask=self_mask, need_weights=False)[0])
        if self.deformable:
            c = self.cross_attn(q + q_pos, mem, refs)
        else:
            c = self.cross_attn(q + q_pos, mem + mem_pos, mem, need_weights=False)[0]
        q = self.n2(q + c)
        return self.n3(q + self.ffn(q))


def group_mask(sizes: tuple[int, ...], device=None) -> torch.Tensor | None:
    """Block-diagonal self-attention mask of query groups: (sum(sizes), sum(sizes)) bool, True where a
    query of one group would attend to another group; None for a single group."""
    if len(sizes) < 2:
        return None
    gid = torch.cat([torch.full((n,), i, device=device) for i, n in enumerate(sizes)])
    return gid[:, None] != gid[None, :]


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

        def cross():
            if cfg.cross_attention != "deformable":
                return None
            return BEVDeformableAttention(D, cfg.num_heads, n_refs, cfg.deform_points, (cfg.bev_h, cfg.bev_w))

        self.layers = nn.ModuleList(DecoderLayer(D, cfg.num_heads, cfg.ffn_dim, cfg.dropout, cross()) for _ in range(L))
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
            base = p_r[:, :, None, :] if refs is None else refs
            out["points"] = torch.sigmoid(delta + inverse_sigmoid(base))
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
        refs = p_r[:, :, None, :].expand(-1, -1, K, -1) if self.refine else None  # identical init
        groups = self.groups
        if denoise is not None:
            n = denoise.refs.shape[1] // self.cfg.denoise.groups  # the padded GT slots: one group per noised copy
            groups = groups + (n,) * self.cfg.denoise.groups
            q = torch.cat([q, self.dn_label((~denoise.positive).long())], 1)
            dn_refs = denoise.refs.to(refs.dtype)
            refs = torch.cat([refs, dn_refs], 1)
            p_r = torch.cat([p_r, dn_refs.mean(2)], 1)
        mask = group_mask(groups, bev.device)
        Qm = sum(self.groups)  # the one-to-one and one-to-many queries
        outs: list[dict] = []
        A = lt = prev = None
        for l, layer in enumerate(self.layers):
            if A is not None:
                q = torch.cat([self.te_gcn[l - 1](self.gcn[l - 1](q[:, :Q], A), te_q, lt), q[:, Q:]], 1)
            p_c = None
            if self.cfg.gcl.gad:
                p_c = self.gad[l].center(q, p_r)
                q_pos = self.center_pos(p_c)
            elif not self.refine:
                q_pos = self.query_pos[None].expand(B, -1, -1)
            if self.refine:
                point_pos = self.point_pos(refs[..., :2].flatten(-2))
                q_pos = point_pos if p_c is None else q_pos + point_pos
                att_refs = refs[..., :2]
            else:
                att_refs = self._refs(p_r, prev)
            q = layer(q, q_pos, bev, bev_pos, att_refs, mask)
            pred = self._heads(l, q, p_r, p_c, refs)
            if self.gal is not None and str(l + 1) in self.gal:
                if prior_bev is None:
                    raise ValueError("GAL is enabled but the batch has no prior_bev")
                q = self.gal[str(l + 1)](q, q_pos, pred["points"], prior_bev)
                pred = self._heads(l, q, p_r, p_c, refs)
            prev = pred["points"].detach()
            p_r = (p_c if p_c is not None else pred["points"].mean(2)).detach().clamp(1e-3, 1 - 1e-3)
            if self.refine:
                refs = prev.clamp(1e-3, 1 - 1e-3)
            if len(groups) > 1:  # the one-to-one queries first, then the one-to-many group, then denoising
                extra = {}
                if len(self.groups) > 1:
                    extra |= {"o2m_logits": pred["logits"][:, Q:Qm], "o2m_points": pred["points"][:, Q:Qm]}
                if denoise is not None:
                    extra |= {"dn_logits": pred["logits"][:, Qm:], "dn_points": pred["points"][:, Qm:]}
                pred = {k: v[:, :Q] for k, v in pred.items()} | extra
            qm = q[:, :Q]
            pred["sim"] = self.similarity[l](qm)
            pred["topology"], A = self.fusion(pred["sim"], to_meters(pred["points"], self.cfg))
            pred["lt"] = lt = self.lt_topology(qm, te_q)
            outs.append(pred)
        return outs, q[:, :Q]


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

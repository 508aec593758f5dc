"""The decoder core shared by the centerline decoder (``hgeo.models.decoder.LaneDecoder``) and the
lane-segment decoder (``hgeo.models.lanesegment.SegmentDecoder``).

``run_layers`` runs a stack of ``DecoderLayer`` (self-attention under the query-group mask,
cross-attention to the BEV features, FFN) with per-layer heads supplied by the decoder as a
``DecoderSteps`` object, GAL after the configured layers, and per-point references refined layer by
layer: each layer's points, detached and clamped into (0, 1), are the next layer's references
(``points_l = sigmoid(delta_l + logit(points_{l-1}))``, ``refine_points``). Per layer l (0-based):

1. ``steps.enter(l, q)``: messages before the layer (the centerline decoder's lane GCNs);
2. ``steps.position(l, q, refs)``: the query position and the cross-attention's reference points;
3. the ``DecoderLayer``;
4. ``steps.heads(l, q, refs)``: the layer's predictions, with ``points (B, Q, K, 3)`` normalised;
5. GAL when ``l + 1`` is in ``gal`` (reads ``points``), then the heads again on the GAL-updated queries,
   so the layer's predictions all come from the same queries;
6. the next references ``points.detach().clamp(1e-3, 1 - 1e-3)`` (when ``refs`` is given);
7. ``steps.leave(l, q, pred)``: the layer's output dict (topology, splitting off query groups).
"""

from __future__ import annotations

from typing import Protocol

import torch
from torch import nn

from .coords import inverse_sigmoid
from .deformable import BEVDeformableAttention

#: references are kept this far inside (0, 1), so that their logits stay finite
REF_EPS = 1e-3


class DecoderLayer(nn.Module):
    """Post-norm DETR decoder layer: self-attn, cross-attn, FFN; ``q_pos`` added to the attention queries
    (and to the keys of global attention). With ``deformable`` the cross-attention samples ``mem`` around
    ``refs`` (``BEVDeformableAttention`` or any module with its call signature) instead of attending to
    every position."""

    def __init__(self, dim: int, heads: int, ffn: int, dropout: float,
                 deformable: nn.Module | None = None) -> None:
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


def decoder_layers(dim: int, heads: int, ffn: int, dropout: float, layers: int, cross_attention: str,
                   make_deformable) -> nn.ModuleList:
    """``layers`` ``DecoderLayer``; ``make_deformable()`` builds each one's deformable cross-attention
    when ``cross_attention == "deformable"`` (global attention otherwise)."""
    return nn.ModuleList(
        DecoderLayer(dim, heads, ffn, dropout, make_deformable() if cross_attention == "deformable" else None)
        for _ in range(layers))


def bev_deformable(dim: int, heads: int, n_refs: int, n_points: int, bev_hw: tuple[int, int], regions: bool = False):
    """A factory of ``BEVDeformableAttention`` modules for ``decoder_layers`` (``regions``: heads-to-regions)."""
    return lambda: BEVDeformableAttention(dim, heads, n_refs, n_points, bev_hw, regions)


def refine_points(delta: torch.Tensor, refs: torch.Tensor) -> torch.Tensor:
    """``sigmoid(delta + logit(refs))``: points as offsets, in inverse-sigmoid space, to the references.

    Shape:
        - delta: :math:`(B, Q, K, 3)`; refs: :math:`(B, Q, K, 3)` or :math:`(B, Q, 1, 3)` normalised.
    """
    return torch.sigmoid(delta + inverse_sigmoid(refs))


def identical_init(ref: torch.Tensor, k: int) -> torch.Tensor:
    """The first per-point references: each query's one reference repeated to its ``k`` points
    (LaneSegNet's identical initialisation). ref (B, Q, 3) -> (B, Q, k, 3)."""
    return ref[:, :, None, :].expand(-1, -1, k, -1)


class DecoderSteps(Protocol):
    """What a decoder adds to ``run_layers`` at each layer l (0-based); an object per forward pass,
    which may keep state from one layer to the next."""

    def enter(self, l: int, q: torch.Tensor) -> torch.Tensor:
        """The queries before layer l (B, Q, D)."""

    def position(self, l: int, q: torch.Tensor, refs: torch.Tensor | None
                 ) -> tuple[torch.Tensor, torch.Tensor | None]:
        """(query position (B, Q, D), cross-attention references (B, Q, R, 2) normalised (u, v) or None)."""

    def heads(self, l: int, q: torch.Tensor, refs: torch.Tensor | None) -> dict:
        """The layer's predictions; ``points (B, Q, K, 3)`` normalised (GAL reads them)."""

    def leave(self, l: int, q: torch.Tensor, pred: dict) -> dict:
        """The layer's output dict."""


def run_layers(layers: nn.ModuleList, steps: DecoderSteps, q: torch.Tensor, mem: torch.Tensor,
               mem_pos: torch.Tensor, *, refs: torch.Tensor | None = None, mask: torch.Tensor | None = None,
               gal: nn.ModuleDict | None = None, prior_bev: torch.Tensor | None = None
               ) -> tuple[list[dict], torch.Tensor]:
    """The decoder loop (module docstring).

    Args:
        layers: the ``DecoderLayer`` stack.
        steps: the decoder's per-layer parts.
        q: the content queries of every group.
        mem, mem_pos: BEV features and their positions.
        refs: the first per-point references (normalised), or None (no per-point refinement: the
            decoder keeps its own references).
        mask: the self-attention group mask (``group_mask``) or None.
        gal: ``{str(layer): GAL}`` (1-based layers) or None.
        prior_bev: GAL's prior.

    Returns:
        (per-layer output dicts of ``steps.leave``, the final queries (B, Q, D)).

    Shape:
        - q: :math:`(B, Q, D)`; mem: :math:`(B, N, D)`; mem_pos: :math:`(1, N, D)`; refs :math:`(B, Q, K, 3)`.

    Raises:
        ValueError: GAL runs and ``prior_bev`` is None.
    """
    outs: list[dict] = []
    for l, layer in enumerate(layers):
        q = steps.enter(l, q)
        q_pos, att_refs = steps.position(l, q, refs)
        q = layer(q, q_pos, mem, mem_pos, att_refs, mask)
        pred = steps.heads(l, q, refs)
        if gal is not None and str(l + 1) in gal:
            if prior_bev is None:
                raise ValueError("GAL is enabled but the batch has no prior_bev")
            q = gal[str(l + 1)](q, q_pos, pred["points"], prior_bev)
            pred = steps.heads(l, q, refs)
        if refs is not None:
            refs = pred["points"].detach().clamp(REF_EPS, 1 - REF_EPS)
        outs.append(steps.leave(l, q, pred))
    return outs, q

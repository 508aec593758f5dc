"""Criterion (unweighted named losses) and ``total_loss`` (the one place weights apply).

Loss keys (always all present, zero when a part is switched off):
``lane_cls`` sigmoid focal over all queries / #GT lanes (with ``ModelConfig.lane_quality`` > 0 the quality
focal loss, the matched queries' targets their localisation quality); ``lane_pts`` matched L1 (normalised BEV
coordinates, mean over points of |du|+|dv|+|dw|) / #GT lanes; ``te_cls`` softmax focal over the 14
classes (unmatched -> no-object) / #GT TEs; ``te_l1`` (cxcywh, summed over 4) and ``te_giou`` (1 - GIoU)
/ #GT TEs; ``topo_ll`` sigmoid focal of the similarity logits (``topology_ll_sim``, TopoLogic supervises them,
not the fused value; ``topology_ll`` when a model gives no similarity) / ``topo_lt`` of the lane-TE
logits, over all query pairs (targets from the matched GT pairs) / #positive pairs; ``center`` L_c =
matched L1 between P_c and the GT centre point (point K // 2), normalised coordinates, / #GT lanes;
``gcl`` the paper's group InfoNCE (``hgeo.models.gcl.info_nce``: a sum over the contributing anchors
of each frame, one positive term per anchor), averaged over the frames of the batch; ``bev_seg`` the
sigmoid focal loss of the auxiliary BEV centerline map (``ModelConfig.bev_seg``) / #cells crossed; and ``aux{k}_lane_cls``,
``aux{k}_lane_pts``, ``aux{k}_topo_ll``, ``aux{k}_topo_lt`` for k = 0..L-2 (own Hungarian matching per
layer: every decoder layer's similarity logits are supervised); ``o2m_lane_cls`` / ``o2m_lane_pts`` (and
their ``aux{k}_`` copies) the one-to-many branch's lane losses, matched to the GT repeated
``one_to_many.repeats`` times, normalised by the repeated count (zero without the branch); ``dn_lane_cls``
/ ``dn_lane_pts`` the denoising queries' (fixed targets: each copy its own GT lane, flipped copies
background; / #positive copies; zero without them). Other normalisers are clamped to
>= 1 and summed over the batch.
"""

from __future__ import annotations

from typing import Any

import torch
import torch.nn.functional as F
from torch import nn

from .bev_targets import centerline_cells
from .config import LossWeights, ModelConfig
from .coords import to_normalized
from .gcl import assign_by_geometry, group_lanes, info_nce
from .inputs import batch_field, optional_batch_field
from .matcher import HungarianMatcher, box_cxcywh_to_xyxy, generalized_box_iou, lane_point_l1

BASE_KEYS = ("lane_cls", "lane_pts", "te_cls", "te_l1", "te_giou", "topo_ll", "topo_lt", "center", "gcl", "bev_seg",
             "o2m_lane_cls", "o2m_lane_pts", "dn_lane_cls", "dn_lane_pts")
AUX_KEYS = ("lane_cls", "lane_pts", "topo_ll", "topo_lt", "o2m_lane_cls", "o2m_lane_pts", "dn_lane_cls", "dn_lane_pts")
#: the lane-segment model's loss keys (``hgeo.models.segment_criterion``), each weighed by the LossWeights field
#: of its name; ``center`` and ``gcl`` as above
SEGMENT_KEYS = ("ls_category", "ls_centerline", "ls_boundary", "ls_line_type", "ls_topology")
#: the vector-map model's loss keys (``hgeo.models.vector_criterion``), each weighed by the LossWeights field of its name
VECTOR_KEYS = ("vm_cls", "vm_pts")
#: loss key -> LossWeights field (the paper's alpha and beta)
WEIGHT_OF = {"center": "alpha", "gcl": "beta"}


def sigmoid_focal(logits: torch.Tensor, targets: torch.Tensor, alpha: float, gamma: float) -> torch.Tensor:
    """Element-wise sigmoid focal loss (RetinaNet), summed."""
    p = logits.sigmoid()
    ce = F.binary_cross_entropy_with_logits(logits, targets, reduction="none")
    p_t = p * targets + (1 - p) * (1 - targets)
    a_t = alpha * targets + (1 - alpha) * (1 - targets)
    return (a_t * (1 - p_t).pow(gamma) * ce).sum()


def quality_focal(logits: torch.Tensor, targets: torch.Tensor, alpha: float, gamma: float) -> torch.Tensor:
    """Element-wise quality focal loss (GFL's QFL with RetinaNet's alpha), summed: ``a_t * |t - p|^gamma *
    BCE(p, t)`` for soft targets t in [0, 1], ``a_t = alpha * t + (1 - alpha) * (1 - t)``. For targets of 0
    and 1 it is `sigmoid_focal`."""
    p = logits.sigmoid()
    ce = F.binary_cross_entropy_with_logits(logits, targets, reduction="none")
    a_t = alpha * targets + (1 - alpha) * (1 - targets)
    return (a_t * (targets - p).abs().pow(gamma) * ce).sum()


def softmax_focal(logits: torch.Tensor, targets: torch.Tensor, gamma: float) -> torch.Tensor:
    """logits (M, C), targets (M,) -> sum of (1 - p_t)^gamma * CE."""
    logp = logits.log_softmax(-1).gather(-1, targets[:, None]).squeeze(-1)
    return (-(1 - logp.exp()).pow(gamma) * logp).sum()


def loss_names(cfg: ModelConfig) -> tuple[str, ...]:
    """The exact keys ``Criterion`` (or, for ``task = "lanesegment"`` / ``"vectormap"``, ``SegmentCriterion`` /
    ``VectorCriterion``) returns for ``cfg``."""
    if cfg.task == "vectormap":
        return VECTOR_KEYS + tuple(f"aux{k}_{n}" for k in range(cfg.decoder_layers - 1) for n in VECTOR_KEYS)
    if cfg.task == "lanesegment":
        return SEGMENT_KEYS + ("center", "gcl") + tuple(
            f"aux{k}_{n}" for k in range(cfg.decoder_layers - 1) for n in SEGMENT_KEYS)
    aux = tuple(f"aux{k}_{n}" for k in range(cfg.decoder_layers - 1) for n in AUX_KEYS)
    return BASE_KEYS + aux


def _float32(x):
    """``x`` with every floating tensor (nested in dicts / lists) cast to float32."""
    if torch.is_tensor(x):
        return x.float() if x.is_floating_point() and x.dtype != torch.float32 else x
    if isinstance(x, dict):
        return {k: _float32(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return type(x)(_float32(v) for v in x)
    return x


class Criterion(nn.Module):
    """``Criterion(matcher, cfg)(outputs, batch) -> dict[str, Tensor]`` of unweighted scalar losses
    (keys: ``loss_names(cfg)``)."""

    def __init__(self, matcher: HungarianMatcher, cfg: ModelConfig) -> None:
        super().__init__()
        self.matcher = matcher
        self.cfg = cfg

    def _lane_losses(self, logits, points, gt, matches, n_lanes):
        target = torch.zeros_like(logits)
        pts_sum = logits.sum() * 0.0
        tau = self.cfg.lane_quality
        for b, (pi, gi) in enumerate(matches):
            if pi.numel():
                pm, gm = points[b, pi.to(points.device)], gt[b, gi.to(gt.device)]
                if tau > 0:  # the matched lane's localisation quality, metres (ModelConfig.lane_quality)
                    quality = torch.exp(-(pm.detach() - gm).norm(dim=-1).mean(-1) / tau)
                    target[b, pi.to(logits.device)] = quality.to(target.dtype)
                else:
                    target[b, pi.to(logits.device)] = 1.0
                p, g = to_normalized(pm, self.cfg), to_normalized(gm, self.cfg)
                pts_sum = pts_sum + (p - g).abs().sum(-1).mean(-1).sum()
        focal = quality_focal if tau > 0 else sigmoid_focal
        cls = focal(logits, target, self.cfg.focal_alpha, self.cfg.focal_gamma) / n_lanes
        return cls, pts_sum / n_lanes

    def forward(self, outputs: dict, batch: Any) -> dict[str, torch.Tensor]:
        cfg = self.cfg
        # matching and losses run in float32 whatever precision the forward ran in (AMP): cdist has no
        # bfloat16 kernel, and focal / GIoU terms lose too much in half precision
        outputs = _float32(outputs)
        lanes, lane_valid = batch_field(batch, "lanes"), batch_field(batch, "lane_valid")
        te_boxes, te_labels, te_valid = batch_field(batch, "te_boxes"), batch_field(batch, "te_labels"), batch_field(batch, "te_valid")
        dev = outputs["lane_logits"].device
        zero = outputs["lane_logits"].sum() * 0.0
        n_lanes = lane_valid.sum().clamp(min=1).to(zero.dtype)
        n_tes = te_valid.sum().clamp(min=1).to(zero.dtype)
        m = self.matcher(outputs, batch)
        lm, tm = m["lanes"], m["tes"]
        losses: dict[str, torch.Tensor] = {}
        losses["lane_cls"], losses["lane_pts"] = self._lane_losses(outputs["lane_logits"], outputs["lane_points"], lanes, lm, n_lanes)

        # traffic elements
        te_logits, te_pred = outputs["te_logits"], outputs["te_boxes"]
        B, Qt, NC = te_logits.shape
        te_target = torch.full((B, Qt), NC - 1, dtype=torch.long, device=dev)
        l1, giou = zero, zero
        for b, (pi, gi) in enumerate(tm):
            if pi.numel():
                pi_d, gi_d = pi.to(dev), gi.to(dev)
                te_target[b, pi_d] = te_labels[b, gi_d]
                pb, gb = te_pred[b, pi_d], te_boxes[b, gi_d]
                l1 = l1 + (pb - gb).abs().sum()
                giou = giou + (1 - torch.diag(generalized_box_iou(box_cxcywh_to_xyxy(pb), box_cxcywh_to_xyxy(gb)))).sum()
        losses["te_cls"] = softmax_focal(te_logits.reshape(-1, NC), te_target.reshape(-1), cfg.focal_gamma) / n_tes
        losses["te_l1"] = l1 / n_tes
        losses["te_giou"] = giou / n_tes

        # topology
        losses["topo_ll"], losses["topo_lt"] = self._topology(
            outputs.get("topology_ll_sim", outputs["topology_ll"]), outputs["topology_lt"], batch, lm, tm)

        # GCL: centre (GAD) and contrastive
        center = zero
        if cfg.gcl.gad and "center_points" in outputs:
            cp = outputs["center_points"]
            mid = cfg.num_points // 2
            for b, (pi, gi) in enumerate(lm):
                if pi.numel():
                    p = to_normalized(cp[b, pi.to(dev)], cfg)
                    gc = to_normalized(lanes[b, gi.to(dev), mid], cfg)
                    center = center + (p - gc).abs().sum()
            center = center / n_lanes
        losses["center"] = center
        losses["gcl"] = self._gcl(outputs, lanes, lane_valid, lm, optional_batch_field(batch, "lane_groups")) if cfg.gcl.contrastive and "gcl_embed" in outputs else zero

        losses["bev_seg"] = zero
        if cfg.bev_seg and "bev_seg" in outputs:
            cells = centerline_cells(lanes, lane_valid, cfg).to(outputs["bev_seg"].dtype)
            losses["bev_seg"] = sigmoid_focal(outputs["bev_seg"], cells, cfg.focal_alpha, cfg.focal_gamma) / cells.sum().clamp(min=1)

        losses["o2m_lane_cls"], losses["o2m_lane_pts"] = self._one_to_many(outputs, lanes, lane_valid, zero)
        dn = outputs.get("denoise")
        losses["dn_lane_cls"], losses["dn_lane_pts"] = self._denoising(outputs, lanes, dn, zero)
        for k, aux in enumerate(outputs.get("aux", [])):
            am = self.matcher.match_lanes(aux["lane_logits"], aux["lane_points"], lanes, lane_valid)
            losses[f"aux{k}_lane_cls"], losses[f"aux{k}_lane_pts"] = self._lane_losses(
                aux["lane_logits"], aux["lane_points"], lanes, am, n_lanes)
            if "topology_ll_sim" in aux:
                losses[f"aux{k}_topo_ll"], losses[f"aux{k}_topo_lt"] = self._topology(
                    aux["topology_ll_sim"], aux["topology_lt"], batch, am, tm)
            else:
                losses[f"aux{k}_topo_ll"] = losses[f"aux{k}_topo_lt"] = zero
            losses[f"aux{k}_o2m_lane_cls"], losses[f"aux{k}_o2m_lane_pts"] = self._one_to_many(aux, lanes, lane_valid, zero)
            losses[f"aux{k}_dn_lane_cls"], losses[f"aux{k}_dn_lane_pts"] = self._denoising(aux, lanes, dn, zero)
        return losses

    def _one_to_many(self, out: dict, lanes, lane_valid, zero) -> tuple[torch.Tensor, torch.Tensor]:
        """Lane losses of the one-to-many queries against every GT lane repeated ``one_to_many.repeats``
        times (one Hungarian matching on the repeated GT); (zero, zero) without the branch."""
        if "o2m_logits" not in out:
            return zero, zero
        r = self.cfg.one_to_many.repeats
        gt, valid = lanes.repeat(1, r, 1, 1), lane_valid.repeat(1, r)
        m = self.matcher.match_lanes(out["o2m_logits"], out["o2m_points"], gt, valid)
        return self._lane_losses(out["o2m_logits"], out["o2m_points"], gt, m, valid.sum().clamp(min=1).to(zero.dtype))

    def _denoising(self, out: dict, lanes, dn, zero) -> tuple[torch.Tensor, torch.Tensor]:
        """Lane losses of the denoising queries against their own GT lanes (no matching); (zero, zero)
        without them. Padding slots count for neither loss."""
        if dn is None or "dn_logits" not in out:
            return zero, zero
        logits, valid, pos = out["dn_logits"], dn.valid, dn.positive
        n = pos.sum().clamp(min=1).to(zero.dtype)
        a, g = self.cfg.focal_alpha, self.cfg.focal_gamma
        cls = sigmoid_focal(logits[valid], pos[valid].to(logits.dtype), a, g) / n
        p = to_normalized(out["dn_points"], self.cfg)[pos]
        t = to_normalized(lanes[:, dn.gt_index], self.cfg)[pos]
        return cls, (p - t).abs().sum(-1).mean(-1).sum() / n

    def _topology(self, topo_ll, topo_lt, batch, lm, tm) -> tuple[torch.Tensor, torch.Tensor]:
        """Focal losses of lane-lane and lane-TE logits against the GT pairs of the matched queries."""
        dev = topo_ll.device
        gt_ll, gt_lt = batch_field(batch, "topology_ll"), batch_field(batch, "topology_lt")
        t_ll = torch.zeros_like(topo_ll)
        t_lt = torch.zeros_like(topo_lt)
        for b, (pi, gi) in enumerate(lm):
            if pi.numel():
                pi_d, gi_d = pi.to(dev), gi.to(dev)
                t_ll[b][pi_d[:, None], pi_d[None, :]] = gt_ll[b][gi_d[:, None], gi_d[None, :]].to(t_ll.dtype)
                ti, tg = tm[b]
                if ti.numel():
                    t_lt[b][pi_d[:, None], ti.to(dev)[None, :]] = gt_lt[b][gi_d[:, None], tg.to(dev)[None, :]].to(t_lt.dtype)
        a, g = self.cfg.focal_alpha, self.cfg.focal_gamma
        return (sigmoid_focal(topo_ll, t_ll, a, g) / t_ll.sum().clamp(min=1),
                sigmoid_focal(topo_lt, t_lt, a, g) / t_lt.sum().clamp(min=1))

    def _gcl(self, outputs, lanes, lane_valid, lm, lane_groups=None) -> torch.Tensor:
        return group_contrastive(outputs["gcl_embed"], outputs["lane_logits"], outputs["lane_points"], lanes,
                                 lane_valid, lm, self.cfg, lane_groups)


def group_contrastive(z: torch.Tensor, logits: torch.Tensor, points_m: torch.Tensor, lanes: torch.Tensor,
                      lane_valid: torch.Tensor, matches: list, cfg: ModelConfig,
                      lane_groups: torch.Tensor | None = None) -> torch.Tensor:
    """The GCL term of a batch: the per-frame group InfoNCE sums (``info_nce``), averaged over the frames.

    Query groups: a matched query takes its GT lane's group (``lane_groups`` when given: the batch's,
    computed once per frame by ``hgeo.train.lane_groups``; else ``group_lanes`` here); an unmatched
    query the group of the
    nearest GT lane (lane L1 in normalised coordinates; ``gcl.unmatched = "nearest_gt"``) or of its
    own shape (``"own_geometry"``). ``gcl.groups = "random"`` permutes the GT groups first (same
    sizes). Anchors = matched queries. The lane-segment model passes its centerlines as the lanes.

    Shape:
        - z: :math:`(B, Q, Dz)`; logits: :math:`(B, Q)` (the scores of the threshold ``gcl.score_threshold``);
          points_m: :math:`(B, Q, K, 3)` metres; lanes: :math:`(B, N, K, 3)` metres; lane_valid: :math:`(B, N)`;
          lane_groups: :math:`(B, N)` int64 or None.
    """
    scores = logits.detach().sigmoid()
    pts_m = points_m.detach()
    pts = to_normalized(pts_m, cfg)
    gcfg = cfg.gcl
    total = z.sum() * 0.0
    for b, (pi, gi) in enumerate(matches):
        if pi.numel() == 0:
            continue
        gt_groups = (group_lanes(lanes[b], lane_valid[b], gcfg) if lane_groups is None
                     else lane_groups[b].to(device=lanes.device, copy=True))
        cols = lane_valid[b].nonzero().flatten()
        if gcfg.groups == "random":
            gt_groups[cols] = gt_groups[cols][torch.randperm(len(cols)).to(cols.device)]
        if gcfg.unmatched == "own_geometry":
            q_groups = assign_by_geometry(pts_m[b], lanes[b, cols], gt_groups[cols], gcfg)
        else:
            d = lane_point_l1(pts[b], to_normalized(lanes[b, cols], cfg))  # (Q, n)
            q_groups = gt_groups[cols[d.argmin(1)]]
        q_groups[pi.to(z.device)] = gt_groups[gi.to(z.device)]
        s, _ = info_nce(z[b], q_groups, scores[b], pi.to(z.device), gcfg.score_threshold, gcfg.temperature)
        total = total + s
    return total / max(len(matches), 1)


def total_loss(losses: dict[str, torch.Tensor], weights: LossWeights) -> torch.Tensor:
    """sum_k w_k * losses[k]: base keys use the field of the same name, except ``center`` (``alpha``) and
    ``gcl`` (``beta``), the paper's names; ``aux{k}_<name>`` (``AUX_KEYS``) use ``<name>`` times
    ``weights.aux`` (``AUX_KEYS``, the lane-segment model's ``SEGMENT_KEYS`` and the vector-map model's ``VECTOR_KEYS``); ``o2m_<name>`` / ``dn_<name>`` use ``<name>`` times ``weights.o2m`` / ``weights.dn``. Unknown keys raise ``KeyError``."""
    total = None
    for name, value in losses.items():
        base, w = name, 1.0
        if name.startswith("aux"):
            base, w = name.split("_", 1)[1], weights.aux
            if base not in AUX_KEYS + SEGMENT_KEYS + VECTOR_KEYS:
                raise KeyError(f"no weight for loss {name!r}")
        elif name not in BASE_KEYS + SEGMENT_KEYS + VECTOR_KEYS:
            raise KeyError(f"no weight for loss {name!r}")
        for branch in ("o2m", "dn"):
            if base.startswith(branch + "_"):
                base, w = base[len(branch) + 1:], w * getattr(weights, branch)
        w = w * getattr(weights, WEIGHT_OF.get(base, base))
        term = w * value
        total = term if total is None else total + term
    if total is None:
        raise ValueError("no losses")
    return total

"""``Batch``: the padded tensors one training step sees, and ``collate`` that builds it.

Shapes follow ``docs/hgeo_design.md`` (B batch, N max lanes, T max traffic elements in the batch;
padding is zeros, ``lane_valid`` / ``te_valid`` mark real rows).
"""

from __future__ import annotations

from dataclasses import dataclass, fields, replace
from typing import Any

import torch

CAMERAS = ("CAM_FRONT", "CAM_FRONT_RIGHT", "CAM_FRONT_LEFT", "CAM_BACK", "CAM_BACK_LEFT", "CAM_BACK_RIGHT")


@dataclass(frozen=True)
class Batch:
    """A collated batch.

    Attributes:
        images: (B, 6, 3, H, W) float32, ImageNet-normalised.
        intrinsics: (B, 6, 3, 3) float32, K of the resized images.
        ego_SE3_cam: (B, 6, 4, 4) float32, camera -> ego (OpenCV camera axes).
        prior_bev: (B, C, Hb, Wb) float32 IPM evidence (>= 0), summed over the cameras (``prior_cams.sum(1)``),
            masked beyond the IPM range.
        prior_cams: (B, 6, C, Hb, Wb) float32 the per-camera shares of ``prior_bev``, or None (a batch
            built without them: then no view can be dropped from a non-zero prior).
        lanes: (B, N, 11, 3) float32 metres (ego).  lane_valid: (B, N) bool.
        te_boxes: (B, T, 4) float32 normalised cxcywh of CAM_FRONT.  te_labels: (B, T) int64 0..12.
        te_valid: (B, T) bool.
        topology_ll: (B, N, N) float32 0/1.  topology_lt: (B, N, T) float32 0/1.
        tokens: (split, segment_id, timestamp) per sample.
        image_hw: (H0, W0) of the original CAM_FRONT image per sample, pixels (for submissions:
            te box pixels = normalised box * (W0, H0)).
        lane_groups: (B, N) int64 the GT lanes' GCL groups (``hgeo.models.gcl.group_lanes``; -1 on
            padding), or None (a batch of samples without ``lane_groups``: the criterion groups the lanes).
    """

    images: torch.Tensor
    intrinsics: torch.Tensor
    ego_SE3_cam: torch.Tensor
    prior_bev: torch.Tensor
    lanes: torch.Tensor
    lane_valid: torch.Tensor
    te_boxes: torch.Tensor
    te_labels: torch.Tensor
    te_valid: torch.Tensor
    topology_ll: torch.Tensor
    topology_lt: torch.Tensor
    tokens: list[tuple[str, str, str]]
    image_hw: list[tuple[int, int]]
    prior_cams: torch.Tensor | None = None
    lane_groups: torch.Tensor | None = None

    def to(self, device: torch.device | str, non_blocking: bool = False) -> Batch:
        """A copy with every tensor on ``device``."""
        return replace(self, **{f.name: getattr(self, f.name).to(device, non_blocking=non_blocking)
                                for f in fields(self) if isinstance(getattr(self, f.name), torch.Tensor)})

    def pin_memory(self) -> Batch:
        return replace(self, **{f.name: getattr(self, f.name).pin_memory()
                                for f in fields(self) if isinstance(getattr(self, f.name), torch.Tensor)})

    def __len__(self) -> int:
        return self.images.shape[0]


def _pad(items: list[torch.Tensor], dims: tuple[int, ...], size: int) -> torch.Tensor:
    """Stack ``items``, zero-padding each along ``dims`` to ``size``."""
    out = []
    for x in items:
        pad = [0] * (2 * x.dim())
        for d in dims:
            pad[2 * (x.dim() - 1 - d) + 1] = size - x.shape[d]
        out.append(torch.nn.functional.pad(x, pad) if any(pad) else x)
    return torch.stack(out)


def collate(samples: list[dict[str, Any]]) -> Batch:
    """Collate dataset samples (``OpenLaneDataset.__getitem__`` dicts) into a ``Batch``.

    Each sample holds ``images (6,3,H,W)``, ``intrinsics (6,3,3)``, ``ego_SE3_cam (6,4,4)``,
    ``prior_bev (C,Hb,Wb)``, ``lanes (n,11,3)``, ``te_boxes (t,4)``, ``te_labels (t,)``,
    ``topology_ll (n,n)``, ``topology_lt (n,t)``, ``token`` and ``image_hw``, and optionally
    ``prior_cams (6,C,Hb,Wb)`` and ``lane_groups (n,)`` (kept when every sample has them).
    Lanes and traffic elements are zero-padded to the batch maximum (at least 1, so no dimension is empty).

    Raises:
        ValueError: on an empty list or inconsistent per-sample shapes.
    """
    if not samples:
        raise ValueError("collate: empty list of samples")
    for s in samples:
        n, t = s["lanes"].shape[0], s["te_boxes"].shape[0]
        if s["topology_ll"].shape != (n, n) or s["topology_lt"].shape != (n, t) or s["te_labels"].shape != (t,):
            raise ValueError(f"collate: sample {s.get('token')} has lanes {tuple(s['lanes'].shape)}, te_boxes "
                             f"{tuple(s['te_boxes'].shape)}, te_labels {tuple(s['te_labels'].shape)}, topology_ll "
                             f"{tuple(s['topology_ll'].shape)}, topology_lt {tuple(s['topology_lt'].shape)}")
    N = max(1, max(s["lanes"].shape[0] for s in samples))
    T = max(1, max(s["te_boxes"].shape[0] for s in samples))
    f32 = torch.float32
    lane_valid = torch.zeros(len(samples), N, dtype=torch.bool)
    te_valid = torch.zeros(len(samples), T, dtype=torch.bool)
    for b, s in enumerate(samples):
        lane_valid[b, : s["lanes"].shape[0]] = True
        te_valid[b, : s["te_boxes"].shape[0]] = True
    try:
        stacked = {k: torch.stack([torch.as_tensor(s[k], dtype=f32) for s in samples])
                   for k in ("images", "intrinsics", "ego_SE3_cam", "prior_bev")}
    except RuntimeError as e:
        shapes = {k: [tuple(s[k].shape) for s in samples] for k in ("images", "intrinsics", "ego_SE3_cam", "prior_bev")}
        raise ValueError(f"collate: per-sample shapes differ: {shapes}") from e
    if all("prior_cams" in s for s in samples):
        try:
            stacked["prior_cams"] = torch.stack([torch.as_tensor(s["prior_cams"], dtype=f32) for s in samples])
        except RuntimeError as e:
            raise ValueError(f"collate: per-sample prior_cams shapes differ: "
                             f"{[tuple(s['prior_cams'].shape) for s in samples]}") from e
    if all("lane_groups" in s for s in samples):
        groups = torch.full((len(samples), N), -1, dtype=torch.int64)
        for b, s in enumerate(samples):
            g = torch.as_tensor(s["lane_groups"], dtype=torch.int64)
            if g.shape != (s["lanes"].shape[0],):
                raise ValueError(f"collate: sample {s.get('token')} has lane_groups {tuple(g.shape)} for "
                                 f"{s['lanes'].shape[0]} lanes")
            groups[b, : len(g)] = g
        stacked["lane_groups"] = groups
    return Batch(
        **stacked,
        lanes=_pad([torch.as_tensor(s["lanes"], dtype=f32) for s in samples], (0,), N),
        lane_valid=lane_valid,
        te_boxes=_pad([torch.as_tensor(s["te_boxes"], dtype=f32) for s in samples], (0,), T),
        te_labels=_pad([torch.as_tensor(s["te_labels"], dtype=torch.int64) for s in samples], (0,), T),
        te_valid=te_valid,
        topology_ll=_pad([torch.as_tensor(s["topology_ll"], dtype=f32) for s in samples], (0, 1), N),
        topology_lt=_pad_lt(samples, N, T),
        tokens=[tuple(s["token"]) for s in samples],
        image_hw=[tuple(s["image_hw"]) for s in samples],
    )


def drop_views(batch: Batch, drop: torch.Tensor) -> Batch:
    """A copy of ``batch`` in which the dropped views are absent from everything the model reads.

    Args:
        batch: the batch; its ``prior_cams`` are needed unless the prior is all zeros.
        drop: which camera views each sample loses.

    Returns:
        The batch with those images zeroed and ``prior_bev`` re-fused from the remaining cameras'
        ``prior_cams`` (a dropped camera's share of the prior is gone with its image).

    Shape:
        - drop: :math:`(B, 6)` bool, cameras in ``CAMERAS`` order.

    Raises:
        ValueError: a ``drop`` of another shape, or a non-zero prior without ``prior_cams``.
    """
    B, N = batch.images.shape[:2]
    if tuple(drop.shape) != (B, N) or drop.dtype != torch.bool:
        raise ValueError(f"drop must be a ({B}, {N}) bool tensor, got {tuple(drop.shape)} {drop.dtype}")
    if not bool(drop.any()):
        return batch
    keep = (~drop).to(batch.images.device)
    images = batch.images * keep[:, :, None, None, None].to(batch.images.dtype)
    if batch.prior_cams is None:
        if bool(batch.prior_bev.any()):
            raise ValueError("drop_views: the batch has a non-zero prior_bev but no prior_cams (per-camera "
                             "priors), so a dropped view's share of the prior cannot be removed")
        return replace(batch, images=images)
    cams = batch.prior_cams * keep[:, :, None, None, None].to(batch.prior_cams.dtype).to(batch.prior_cams.device)
    return replace(batch, images=images, prior_cams=cams, prior_bev=cams.sum(1))


def random_view_drop(batch_size: int, probability: float, generator: torch.Generator,
                     num_views: int = len(CAMERAS)) -> torch.Tensor:
    """``train.drop_views``: each sample loses one uniformly drawn view with ``probability``.

    Returns:
        (batch_size, num_views) bool mask for ``drop_views`` (at most one True per row).
    """
    hit = torch.rand(batch_size, generator=generator) < probability
    which = torch.randint(num_views, (batch_size,), generator=generator)
    mask = torch.zeros(batch_size, num_views, dtype=torch.bool)
    mask[torch.arange(batch_size), which] = hit
    return mask


def rotate_half_turn(batch: Batch, turn: torch.Tensor) -> Batch:
    """BEV data augmentation: the chosen samples seen from an ego frame turned by 180 degrees about z.

    In the turned frame a point ``(x, y, z)`` of the ego frame is at ``(-x, -y, z)``: the GT lanes are
    mapped so (point order, hence direction and topology, kept), the cameras' poses become
    ``turned_SE3_ego @ ego_SE3_cam``, so the BEV encoder's pillars project to the same image
    pixels as before the turn, and the prior rasters are turned with the grid. The images, the
    traffic elements (front-camera boxes) and every topology matrix are unchanged. On the
    symmetric BEV range (``data.bev_range``: ``x in [-x_half, x_half]``, ``y in [-y_half, y_half]``)
    the turn is exact: every GT point stays in range and a raster cell maps onto a cell.
    Right-hand traffic stays right-hand, which a mirror would not keep.

    Args:
        batch: the batch.
        turn: which samples are turned.

    Returns:
        A copy of ``batch`` with those samples turned (``batch`` itself when none is).

    Shape:
        - turn: :math:`(B,)` bool.

    Raises:
        ValueError: a ``turn`` of another shape or dtype.
    """
    B = len(batch)
    if tuple(turn.shape) != (B,) or turn.dtype != torch.bool:
        raise ValueError(f"turn must be a ({B},) bool tensor, got {tuple(turn.shape)} {turn.dtype}")
    if not bool(turn.any()):
        return batch
    turned_SE3_ego = torch.diag(torch.tensor([-1.0, -1.0, 1.0, 1.0], dtype=batch.ego_SE3_cam.dtype,
                                             device=batch.ego_SE3_cam.device))
    sel = turn.to(batch.lanes.device)
    flip_xy = torch.tensor([-1.0, -1.0, 1.0], dtype=batch.lanes.dtype, device=batch.lanes.device)
    lanes = torch.where(sel[:, None, None, None], batch.lanes * flip_xy, batch.lanes)
    poses = torch.where(sel.to(batch.ego_SE3_cam.device)[:, None, None, None],
                        turned_SE3_ego @ batch.ego_SE3_cam, batch.ego_SE3_cam)
    prior = torch.where(sel.to(batch.prior_bev.device)[:, None, None, None],
                        batch.prior_bev.flip(-2, -1), batch.prior_bev)
    cams = batch.prior_cams
    if cams is not None:
        cams = torch.where(sel.to(cams.device)[:, None, None, None, None], cams.flip(-2, -1), cams)
    return replace(batch, lanes=lanes, ego_SE3_cam=poses, prior_bev=prior, prior_cams=cams)


def random_half_turn(batch_size: int, probability: float, generator: torch.Generator) -> torch.Tensor:
    """``train.bev_half_turn``: each sample is turned (``rotate_half_turn``) with ``probability``.

    Returns:
        (batch_size,) bool.
    """
    return torch.rand(batch_size, generator=generator) < probability


def _pad_lt(samples, N: int, T: int) -> torch.Tensor:
    out = torch.zeros(len(samples), N, T)
    for b, s in enumerate(samples):
        x = torch.as_tensor(s["topology_lt"], dtype=torch.float32)
        out[b, : x.shape[0], : x.shape[1]] = x
    return out


__all__ = ["CAMERAS", "Batch", "collate", "drop_views", "random_half_turn", "random_view_drop", "rotate_half_turn"]

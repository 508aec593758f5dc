"""StreamMapNet's streaming memory: the previous frame's BEV features and queries, carried into the
current ego frame by the ego motion.

- ``ego_motion``: the rigid transform from the previous ego frame to the current one, from the two
  frame poses (ego -> global): ``cur_from_prev = inv(pose_cur) @ pose_prev``.
- ``warp_bev``: the previous BEV features resampled (bilinear, ``grid_sample``) at each current cell
  centre carried into the previous frame (``prev_from_cur``, on the ground plane z = 0); cells that
  come from outside the previous grid are zero and marked invalid.
- ``BEVFusion``: a convolutional GRU (StreamMapNet) whose hidden state is the warped memory and whose
  input is the current BEV; the fused features replace the current ones where the memory is valid.
- ``QueryPropagation``: the previous frame's highest-scoring queries, their points moved by the ego
  motion (they become the first references of those queries) and their content updated from the
  motion (StreamMapNet's pose-conditioned query update: an MLP of the query and the flattened motion).

The BEV grid follows ``hgeo.models.coords``: row 0 is the front (largest x), column 0 the left
(largest y).
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn

from .config import ModelConfig
from .coords import bev_cell_uv, to_meters, to_normalized
from .decoder_core import REF_EPS


def ego_motion(pose_prev: torch.Tensor, pose_cur: torch.Tensor) -> torch.Tensor:
    """``cur_from_prev = inv(pose_cur) @ pose_prev`` in float64: a point of the previous ego frame in the
    current one.

    Shape:
        - pose_prev, pose_cur: :math:`(B, 4, 4)` ego -> global; output :math:`(B, 4, 4)` float64.
    """
    if pose_prev.shape != pose_cur.shape or pose_prev.shape[-2:] != (4, 4):
        raise ValueError(f"poses must be (B, 4, 4) alike, got {tuple(pose_prev.shape)}, {tuple(pose_cur.shape)}")
    return torch.linalg.inv(pose_cur.double()) @ pose_prev.double()


def transform_points(points: torch.Tensor, T: torch.Tensor) -> torch.Tensor:
    """Apply rigid transforms to metre points.

    Shape:
        - points: :math:`(B, ..., 3)`; T: :math:`(B, 4, 4)`; output like ``points`` (its dtype).
    """
    if points.shape[-1] != 3 or T.shape != (points.shape[0], 4, 4):
        raise ValueError(f"points must be (B, ..., 3) and T (B, 4, 4), got {tuple(points.shape)}, {tuple(T.shape)}")
    flat = points.reshape(points.shape[0], -1, 3).double()
    out = flat @ T[:, :3, :3].transpose(1, 2) + T[:, None, :3, 3]
    return out.reshape(points.shape).to(points.dtype)


def warp_bev(prev: torch.Tensor, cur_from_prev: torch.Tensor, cfg: ModelConfig) -> tuple[torch.Tensor, torch.Tensor]:
    """The previous frame's BEV features in the current ego frame (module docstring).

    Args:
        prev: the previous BEV features, on the grid ``cfg.bev_h`` x ``cfg.bev_w`` over the BEV range.
        cur_from_prev: ``ego_motion(pose_prev, pose_cur)``.
        cfg: the grid.

    Returns:
        (warped features, valid): valid is 1 where the cell's source lies inside the previous grid.

    Shape:
        - prev: :math:`(B, D, h, w)`; cur_from_prev: :math:`(B, 4, 4)`; output :math:`(B, D, h, w)`,
          :math:`(B, 1, h, w)`.
    """
    B, _, h, w = prev.shape
    if (h, w) != (cfg.bev_h, cfg.bev_w) or cur_from_prev.shape != (B, 4, 4):
        raise ValueError(f"prev must be (B, D, {cfg.bev_h}, {cfg.bev_w}) and cur_from_prev (B, 4, 4), got "
                         f"{tuple(prev.shape)}, {tuple(cur_from_prev.shape)}")
    uv = bev_cell_uv(h, w, prev.device, torch.float64)  # (h, w, 2) the current cells
    xy = to_meters(uv, cfg)
    cells = torch.cat([xy, torch.zeros_like(xy[..., :1])], -1).reshape(1, h * w, 3).expand(B, -1, -1)
    src = transform_points(cells, torch.linalg.inv(cur_from_prev.double()))  # in the previous frame
    suv = to_normalized(src[..., :2], cfg)
    grid = torch.stack([1 - 2 * suv[..., 1], 1 - 2 * suv[..., 0]], -1).reshape(B, h, w, 2)  # (x: columns, y: rows)
    warped = F.grid_sample(prev, grid.to(prev.dtype), mode="bilinear", padding_mode="zeros", align_corners=False)
    valid = ((grid.abs() <= 1).all(-1)).to(prev.dtype)[:, None]
    return warped, valid


class BEVFusion(nn.Module):
    """A convolutional GRU cell: ``fuse(cur (B, D, h, w), memory (B, D, h, w), valid (B, 1, h, w))`` ->
    (B, D, h, w); the current features where the memory is invalid."""

    def __init__(self, dim: int) -> None:
        super().__init__()
        self.gates = nn.Conv2d(2 * dim, 2 * dim, 3, padding=1)
        self.candidate = nn.Conv2d(2 * dim, dim, 3, padding=1)
        self.norm = nn.GroupNorm(1, dim)

    def forward(self, cur: torch.Tensor, memory: torch.Tensor, valid: torch.Tensor) -> torch.Tensor:
        z, r = torch.sigmoid(self.gates(torch.cat([cur, memory], 1))).chunk(2, 1)
        n = torch.tanh(self.candidate(torch.cat([cur, r * memory], 1)))
        fused = self.norm((1 - z) * memory + z * n + cur)
        return valid * fused + (1 - valid) * cur


class QueryPropagation(nn.Module):
    """``forward(q (B, Q, D), scores (B, Q), points (B, Q, P, 3) normalised, cur_from_prev (B, 4, 4))`` ->
    (queries (B, k, D), points (B, k, P, 3) normalised in the current frame): the k =
    ``vectormap.memory_queries`` highest-scoring queries, moved (module docstring)."""

    def __init__(self, cfg: ModelConfig) -> None:
        super().__init__()
        self.cfg, self.k = cfg, cfg.vectormap.memory_queries
        D = cfg.embed_dim
        self.update = nn.Sequential(nn.Linear(D + 12, D), nn.ReLU(inplace=True), nn.Linear(D, D))
        self.norm = nn.LayerNorm(D)

    def forward(self, q, scores, points, cur_from_prev):
        idx = scores.topk(self.k, dim=1).indices  # (B, k)
        q = torch.gather(q, 1, idx[..., None].expand(-1, -1, q.shape[-1]))
        pts = torch.gather(points, 1, idx[..., None, None].expand(-1, -1, *points.shape[2:]))
        moved = transform_points(to_meters(pts, self.cfg), cur_from_prev)
        moved = to_normalized(moved, self.cfg).clamp(REF_EPS, 1 - REF_EPS)
        span = torch.tensor([self.cfg.x_range[1] - self.cfg.x_range[0], self.cfg.y_range[1] - self.cfg.y_range[0],
                             self.cfg.z_range[1] - self.cfg.z_range[0]], dtype=torch.float64, device=q.device)
        motion = torch.cat([cur_from_prev[:, :3, :3].flatten(1), cur_from_prev[:, :3, 3] / span], 1).to(q.dtype)
        q = self.norm(q + self.update(torch.cat([q, motion[:, None].expand(-1, q.shape[1], -1)], -1)))
        return q, moved


__all__ = ["BEVFusion", "QueryPropagation", "ego_motion", "transform_points", "warp_bev"]

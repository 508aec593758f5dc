"""Dense BEV targets from the GT centerlines, for the auxiliary BEV segmentation loss (``bev_seg``)."""

from __future__ import annotations

import torch
import torch.nn.functional as F

from .config import ModelConfig
from .coords import to_normalized


def centerline_cells(lanes: torch.Tensor, lane_valid: torch.Tensor, cfg: ModelConfig, samples: int = 64) -> torch.Tensor:
    """Which cells of the BEV encoder's grid a GT centerline passes through.

    Each valid polyline is resampled at ``samples`` points evenly spaced in its point index (linear
    between the GT points, dense enough for the 2 m cells of a 100 m lane) and every cell holding
    one of them is set. Cells follow ``bev_cell_uv``: row 0 is the front (u = 1), column 0 the left.

    Args:
        lanes: GT centerlines in ego metres.
        lane_valid: which rows of ``lanes`` are real.
        cfg: the model config (``bev_h``, ``bev_w`` and the BEV range).
        samples: points per polyline after resampling (>= 2).

    Returns:
        (B, bev_h, bev_w) float 0/1 targets.

    Shape:
        - lanes: :math:`(B, N, K, 3)`, K >= 2.
        - lane_valid: :math:`(B, N)` bool.
    """
    if lanes.dim() != 4 or lanes.shape[-1] != 3 or lanes.shape[2] < 2 or lane_valid.shape != lanes.shape[:2]:
        raise ValueError(f"lanes must be (B, N, K>=2, 3) and lane_valid (B, N), got {tuple(lanes.shape)} "
                         f"and {tuple(lane_valid.shape)}")
    if samples < 2:
        raise ValueError(f"samples must be >= 2, got {samples}")
    B, N, K, _ = lanes.shape
    h, w = cfg.bev_h, cfg.bev_w
    target = torch.zeros(B, h * w, device=lanes.device, dtype=torch.float32)
    if N == 0:
        return target.view(B, h, w)
    uv = to_normalized(lanes[..., :2].float(), cfg)  # (B, N, K, 2)
    dense = F.interpolate(uv.reshape(B * N, K, 2).transpose(1, 2), size=samples, mode="linear",
                          align_corners=True).transpose(1, 2).reshape(B, N, samples, 2)
    row = ((1.0 - dense[..., 0]) * h).floor().long()
    col = ((1.0 - dense[..., 1]) * w).floor().long()
    inside = (row >= 0) & (row < h) & (col >= 0) & (col < w) & lane_valid[:, :, None]
    b = torch.arange(B, device=lanes.device)[:, None, None].expand_as(row)
    target[b[inside], (row * w + col)[inside]] = 1.0
    return target.view(B, h, w)


__all__ = ["centerline_cells"]

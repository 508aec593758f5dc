"""A small fake lane-segment batch (a test input), on the camera fields of ``conftest.fake_batch``."""

from __future__ import annotations

import torch

from hgeo.data.segment_batch import SegmentBatch

from .conftest import fake_batch


def fake_segment_batch(B: int = 2, N: int = 3, seed: int = 0) -> SegmentBatch:
    """Straight lane segments along x (3.5 m wide), the last GT slot of the first sample padding, one
    pedestrian crossing (category 1) per sample, one successor edge 0 -> 1."""
    cams = fake_batch(B=B, seed=seed)
    t = torch.linspace(0, 1, 10)
    seg = torch.zeros(B, N, 3, 10, 3)
    for b in range(B):
        for n in range(N):
            seg[b, n, :, :, 0] = -20 + 15 * n + 5 * b + 15 * t
            seg[b, n, :, :, 1] = torch.tensor([0.0, 1.75, -1.75])[:, None] + 4 * n - 4
    valid = torch.ones(B, N, dtype=torch.bool)
    valid[0, -1] = False
    labels = torch.zeros(B, N, dtype=torch.int64)
    labels[:, 1] = 1
    types = torch.randint(0, 3, (B, N), generator=torch.Generator().manual_seed(seed)) * (labels == 0)
    topo = torch.zeros(B, N, N)
    topo[:, 0, 2] = 1
    topo = topo * valid[:, :, None] * valid[:, None, :]
    return SegmentBatch(images=cams.images, intrinsics=cams.intrinsics, ego_SE3_cam=cams.ego_SE3_cam,
                        prior_bev=cams.prior_bev, segments=seg, segment_valid=valid, segment_labels=labels,
                        left_types=types, right_types=types.flip(1), topology_lsls=topo, tokens=cams.tokens,
                        image_hw=cams.image_hw)

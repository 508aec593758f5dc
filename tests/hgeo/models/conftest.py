"""A small fake batch with exactly the Batch fields of docs/hgeo_design.md (a test input)."""

from __future__ import annotations

import math

import pytest
import torch

from hgeo.data.batch import Batch


def make_intrinsics(H: int, W: int) -> torch.Tensor:
    f = W / 2.0
    return torch.tensor([[f, 0, W / 2], [0, f, H / 2], [0, 0, 1.0]])


def make_extrinsics() -> torch.Tensor:
    """ego_SE3_cam for six cameras at yaw 0, -55, 55, 180, 125, -125 deg, 1.5 m high, OpenCV axes."""
    out = []
    # OpenCV cam axes (x right, y down, z forward) -> ego (x fwd, y left, z up) for a forward camera
    base = torch.tensor([[0, 0, 1.0], [-1, 0, 0], [0, -1, 0]])
    for yaw in (0, -55, 55, 180, 125, -125):
        a = math.radians(yaw)
        Rz = torch.tensor([[math.cos(a), -math.sin(a), 0], [math.sin(a), math.cos(a), 0], [0, 0, 1.0]])
        T = torch.eye(4)
        T[:3, :3] = Rz @ base
        T[:3, 3] = torch.tensor([1.0, 0.0, 1.5])
        out.append(T)
    return torch.stack(out)


def straight_lane(x0: float, x1: float, y: float, n: int = 11) -> torch.Tensor:
    """(n, 3) metres: a lane from x0 to x1 at lateral offset y, z = 0."""
    pts = torch.zeros(n, 3)
    pts[:, 0] = torch.linspace(x0, x1, n)
    pts[:, 1] = y
    return pts


def fake_batch(B: int = 2, H: int = 36, W: int = 64, N: int = 3, T: int = 2, C: int = 4, empty_first: bool = False,
               seed: int = 0) -> Batch:
    g = torch.Generator().manual_seed(seed)
    lanes = torch.zeros(B, N, 11, 3)
    t = torch.linspace(0, 1, 11)
    for b in range(B):
        for n in range(N):
            x0 = -30 + 20 * n + 5 * b
            y0 = -10 + 8 * n
            if n % 2:  # perpendicular to the others (a second straight orientation group)
                lanes[b, n, :, 0] = x0
                lanes[b, n, :, 1] = -20 + 40 * t
            else:
                lanes[b, n, :, 0] = x0 + 30 * t
                lanes[b, n, :, 1] = y0 + (n - 1) * 10 * t
    lane_valid = torch.ones(B, N, dtype=torch.bool)
    lane_valid[:, -1] = False
    te_valid = torch.ones(B, T, dtype=torch.bool)
    if empty_first:
        lane_valid[0] = False
        te_valid[0] = False
    topo_ll = torch.zeros(B, N, N)
    topo_ll[:, 0, 1] = 1
    topo_lt = torch.zeros(B, N, T)
    topo_lt[:, 0, 0] = 1
    prior = (torch.rand(B, C, 200, 100, generator=g) > 0.995).float()
    return Batch(
        images=torch.randn(B, 6, 3, H, W, generator=g),
        intrinsics=make_intrinsics(H, W).expand(B, 6, 3, 3).clone(),
        ego_SE3_cam=make_extrinsics().expand(B, 6, 4, 4).clone(),
        prior_bev=prior,
        lanes=lanes, lane_valid=lane_valid,
        te_boxes=torch.tensor([0.3, 0.4, 0.1, 0.2]).expand(B, T, 4).clone() + 0.1 * torch.rand(B, T, 4, generator=g),
        te_labels=torch.randint(0, 13, (B, T), generator=g), te_valid=te_valid,
        topology_ll=topo_ll * lane_valid[:, :, None] * lane_valid[:, None, :],
        topology_lt=topo_lt * lane_valid[:, :, None] * te_valid[:, None, :],
        tokens=[("train", "seg", str(i)) for i in range(B)], image_hw=[(H * 10, W * 10)] * B,
    )


@pytest.fixture
def batch() -> Batch:
    return fake_batch()

"""Missing-view evaluation: a dropped camera is absent from the images and from the prior."""

import math

import torch

from hgeo.data import DataConfig, collate
from hgeo.data.batch import CAMERAS
from hgeo.data.ipm import camera_coverage, ipm, ipm_range_mask
from hgeo.train.evaluate import drop_cameras, parse_cams

from .standin import SyntheticDataset


def _rig(H: int, W: int) -> tuple[torch.Tensor, torch.Tensor]:
    """K (1, 6, 3, 3) and ego_SE3_cam (1, 6, 4, 4): six cameras at yaw 0, -55, 55, 180, 125, -125 deg, 1.5 m up."""
    K = torch.tensor([[W / 2.0, 0, W / 2], [0, W / 2.0, H / 2], [0, 0, 1.0]])
    base = torch.tensor([[0, 0, 1.0], [-1, 0, 0], [0, -1, 0]])  # OpenCV camera -> ego for a forward camera
    Ts = []
    for yaw in (0, -55, 55, 180, 125, -125):
        a = math.radians(yaw)
        T = torch.eye(4)
        T[:3, :3] = torch.tensor([[math.cos(a), -math.sin(a), 0], [math.sin(a), math.cos(a), 0], [0, 0, 1.0]]) @ base
        T[:3, 3] = torch.tensor([1.0, 0.0, 1.5])
        Ts.append(T)
    return K.expand(1, 6, 3, 3).clone(), torch.stack(Ts)[None]


def test_dropping_cam_front_zeroes_the_prior_cells_only_it_covers():
    from dataclasses import replace
    b = collate([SyntheticDataset(1)[0]])
    cfg = DataConfig()
    K, T = _rig(36, 64)
    b = replace(b, images=torch.ones(1, 6, 3, 36, 64), intrinsics=K, ego_SE3_cam=T)
    maps = torch.ones(1, 6, 4, 36, 64)  # every camera sees every class everywhere it looks
    cams = ipm(maps, K, T, cfg, fuse=False)
    b = replace(b, prior_cams=cams, prior_bev=cams.sum(1))
    covered = cams[0, :, 0] > 0  # (6, H, W): the cells each camera puts evidence in
    front_only = covered[0] & ~covered[1:].any(0)
    others = covered[1:].any(0) & ~covered[0]
    # the prior cells CAM_FRONT covers include its image footprint inside the IPM range
    seen = camera_coverage(K[:, :1], T[:, :1], (36, 64), cfg)[0] & ipm_range_mask(cfg)
    assert (seen & ~covered[0]).sum() == 0
    assert front_only.sum() > 100 and others.sum() > 100
    d = drop_cameras(b, parse_cams("CAM_FRONT"))
    assert d.images[:, CAMERAS.index("CAM_FRONT")].abs().sum() == 0
    assert d.prior_bev[0][:, front_only].sum() == 0                     # nothing of CAM_FRONT is left
    assert torch.equal(d.prior_bev[0][:, others], b.prior_bev[0][:, others])  # the other views are intact
    assert torch.equal(d.images[:, 1:], b.images[:, 1:])

import numpy as np
import pytest
import torch

from hgeo.data.config import DataConfig
from hgeo.data.ipm import bev_cell_centers, fuse_cameras, ground_homography, ipm, ipm_range_mask


def _front_cam():
    K = torch.tensor([[250.0, 0, 160], [0, 250.0, 90], [0, 0, 1]])
    T = torch.eye(4)
    T[:3, :3] = torch.tensor([[0.0, 0, 1], [-1, 0, 0], [0, -1, 0]])  # OpenCV cam -> ego (x fwd, y left, z up)
    T[:3, 3] = torch.tensor([1.7, 0.0, 1.55])
    return K, T


def test_cell_centers_convention():
    c = bev_cell_centers(DataConfig())
    assert c.shape == (200, 100, 2)
    assert torch.allclose(c[0, 0], torch.tensor([51.2 - 0.256, 25.6 - 0.256]))
    assert torch.allclose(c[-1, -1], torch.tensor([-51.2 + 0.256, -25.6 + 0.256]))


def test_homography_matches_projection_and_round_trip():
    K, T = _front_cam()
    for z0 in (0.0, 0.3):
        H = ground_homography(K.double(), T.double(), z0)
        pts = np.array([[10.0, 2.0], [25.0, -3.5], [5.0, 0.0]])
        cam_SE3_ego = np.linalg.inv(T.double().numpy())
        for x, y in pts:
            pc = cam_SE3_ego @ np.array([x, y, z0, 1.0])
            uv = (K.double().numpy() @ pc[:3])
            uv = uv[:2] / uv[2]
            ph = H.numpy() @ np.array([x, y, 1.0])
            assert np.allclose(ph[:2] / ph[2], uv, atol=1e-6)
            back = np.linalg.inv(H.numpy()) @ np.array([*uv, 1.0])
            assert np.allclose(back[:2] / back[2], [x, y], atol=1e-6)
    # hand-computed: a ground point 10 m ahead on the axis -> u = cx, v = cy + f * 1.55 / (10 - 1.7)
    H = ground_homography(K.double(), T.double(), 0.0).numpy()
    p = H @ np.array([10.0, 0.0, 1.0])
    assert np.allclose(p[:2] / p[2], [160.0, 90.0 + 250.0 * 1.55 / 8.3])


def test_ipm_puts_a_painted_ground_point_in_its_cell():
    K, T = _front_cam()
    cfg = DataConfig()
    x, y = 12.0, 1.5
    H = ground_homography(K.double(), T.double()).numpy()
    p = H @ np.array([x, y, 1.0])
    u, v = p[:2] / p[2]
    maps = torch.zeros(1, 2, 180, 320)
    maps[0, 1, int(v) - 2:int(v) + 3, int(u) - 2:int(u) + 3] = 1.0
    bev = ipm(maps, K[None], T[None], cfg)
    assert bev.shape == (2, 200, 100) and bev[0].sum() == 0
    i, j = np.unravel_index(bev[1].argmax().item(), (200, 100))
    c = bev_cell_centers(cfg)[i, j]
    assert abs(c[0] - x) < 1.0 and abs(c[1] - y) < 0.6
    assert bev.max() <= 1.0 and bev.min() >= 0.0
    # nothing behind the camera and nothing beyond the IPM range
    assert bev[:, bev_cell_centers(cfg)[..., 0] < 1.7].sum() == 0
    assert bev[:, ~ipm_range_mask(cfg)].sum() == 0


def test_fusion_is_the_sum_over_cameras_not_clamped():
    """Eq. 1 of the paper: Map_bev = sum_n IPM(Map_n); three overlapping 0.4 views give 1.2."""
    K, T = _front_cam()
    maps = torch.full((1, 2, 1, 180, 320), 0.4)
    bev = ipm(maps, K[None, None].expand(1, 2, 3, 3), T[None, None].expand(1, 2, 4, 4))
    assert bev.shape == (1, 1, 200, 100)
    assert torch.isclose(bev.max(), torch.tensor(0.8))
    maps = torch.full((1, 3, 1, 180, 320), 0.4)
    bev = ipm(maps, K[None, None].expand(1, 3, 3, 3), T[None, None].expand(1, 3, 4, 4))
    assert torch.isclose(bev.max(), torch.tensor(1.2))
    per_cam = ipm(maps, K[None, None].expand(1, 3, 3, 3), T[None, None].expand(1, 3, 4, 4), fuse=False)
    assert torch.equal(fuse_cameras(per_cam), bev)


def test_shape_errors():
    K, T = _front_cam()
    with pytest.raises(ValueError, match=r"\(1, 2, 3\)"):
        ipm(torch.zeros(1, 2, 3), K, T)
    with pytest.raises(ValueError, match="intrinsics"):
        ipm(torch.zeros(1, 6, 2, 9, 16), torch.zeros(1, 5, 3, 3), torch.zeros(1, 6, 4, 4))
    with pytest.raises(ValueError, match=r"\(3, 4\)"):
        ground_homography(K, torch.zeros(3, 4))


def test_camera_coverage_is_the_front_view_only():
    from hgeo.data.ipm import camera_coverage

    K, T = _front_cam()
    cov = camera_coverage(K[None, None], T[None, None], (180, 320))
    assert cov.shape == (1, 200, 100) and cov.dtype == torch.bool
    c = bev_cell_centers(DataConfig())
    assert not cov[0][c[..., 0] < 1.7].any()  # behind the camera
    i, j = (c[..., 0] - 20).abs().argmin(dim=0)[0], (c[0, :, 1]).abs().argmin()
    assert cov[0, i, j]  # 20 m straight ahead
    # the ground under the camera is below the bottom image edge: v = cy + f * 1.55 / (x - 1.7) > 180
    near = (c[..., 0] > 1.7) & (c[..., 0] < 1.7 + 250 * 1.55 / 90 - 0.3) & (c[..., 1].abs() < 0.3)
    assert near.any() and not cov[0][near].any()



# ---------------------------------------------------------------------------- raised classes (foot_mask)

KERB_Y, KERB_H = 7.7, 0.12  # a kerb face along x at y = 7.7 m, 0.12 m tall; BEV cell [7.68, 8.192] holds [7.7, 8.1]


def _left_cam():
    K = torch.tensor([[250.0, 0, 160], [0, 250.0, 90], [0, 0, 1]])
    T = torch.eye(4)
    # OpenCV cam looking along +y (left): z_cam = +y_ego, x_cam = -x_ego, y_cam = -z_ego
    T[:3, :3] = torch.tensor([[-1.0, 0, 0], [0, 0, 1], [0, -1, 0]])
    T[:3, 3] = torch.tensor([0.0, 0.0, 1.55])
    return K, T


def _kerb_face_maps(K, T, h=180, w=320):
    """Channel 0: pixels whose centre ray hits the face {y = KERB_Y, 0 <= z <= KERB_H} (hand ray cast);
    channel 1: pixels whose ray meets the ground (z = 0) in the 1 m strip y in [3, 4] (paint)."""
    v, u = torch.meshgrid(torch.arange(h) + 0.5, torch.arange(w) + 0.5, indexing="ij")
    rays = torch.einsum("ij,hwj->hwi", T[:3, :3] @ torch.linalg.inv(K), torch.stack([u, v, torch.ones_like(u)], -1))
    o = T[:3, 3]
    s = (KERB_Y - o[1]) / rays[..., 1]
    z = o[2] + s * rays[..., 2]
    face = (s > 0) & (z >= 0) & (z <= KERB_H)
    g = -o[2] / rays[..., 2]
    y = o[1] + g * rays[..., 1]
    paint = (g > 0) & (y >= 3) & (y <= 4)
    return torch.stack([face, paint]).float()[None]  # (N=1, C=2, h, w)


def test_raised_class_is_kept_at_its_foot_only():
    from hgeo.data.ipm import foot_channels

    K, T = _left_cam()
    cfg = DataConfig(ipm_range=(30.0, 15.0))
    maps = _kerb_face_maps(K, T)
    assert maps[0, 0].sum() > 100  # the face is seen
    c = bev_cell_centers(cfg)
    flat = ipm(maps, K[None], T[None], cfg)
    footed = ipm(maps, K[None], T[None], cfg, foot=(0,))
    on_flat, on_foot = flat[0] > 0.5, footed[0] > 0.5
    # flat-ground IPM smears the face outward to y = KERB_Y * H / (H - h) = 8.35 m: a second cell row
    assert (c[..., 1][on_flat] > 8.192).any()
    # at its foot the face covers [7.7, 8.1] = one cell row, all along the view
    assert on_foot.any() and torch.all((c[..., 1][on_foot] > 7.68) & (c[..., 1][on_foot] < 8.192))
    xs = c[..., 0][on_foot]
    assert xs.min() < -3 and xs.max() > 3
    # the paint channel is untouched
    assert torch.equal(flat[1], footed[1])
    # the default config names road_boundary; C must match the prior's classes to name channels
    assert foot_channels(DataConfig()) == (1,) and foot_channels(DataConfig(), 2) == ()


def test_foot_mask_shape_and_empty_input():
    from hgeo.data.ipm import foot_mask

    K, T = _left_cam()
    cfg = DataConfig()
    maps = _kerb_face_maps(K, T)[None]  # (B=1, N=1, C=2, h, w)
    m = foot_mask(maps, K[None, None], T[None, None], cfg, (400, 200))
    assert m.shape == (1, 1, 2, 400, 200) and m.dtype == torch.bool and m[0, 0, 0].any()
    empty = foot_mask(torch.zeros_like(maps), K[None, None], T[None, None], cfg, (400, 200))
    assert not empty.any()


def test_foot_channel_errors():
    K, T = _left_cam()
    with pytest.raises(ValueError, match="foot channels"):
        ipm(_kerb_face_maps(K, T), K[None], T[None], DataConfig(), foot=(2,))
    with pytest.raises(ValueError, match="data.ipm_foot_classes"):
        DataConfig(ipm_foot_classes=("kerb",))
    with pytest.raises(ValueError, match="data.ipm_foot_radius"):
        DataConfig(ipm_foot_radius=0.0)

"""hgeo prior's scoring pieces: reference pooling and the observed-cell mask."""

import numpy as np
import pytest
import torch

from hgeo.data.config import DataConfig
from hgeo.data.ipm import bev_cell_centers, camera_coverage, ground_homography
from hgeo.prior_score import _pool_any, observed_cells


def _front_cam():
    K = torch.tensor([[250.0, 0, 160], [0, 250.0, 90], [0, 0, 1]], dtype=torch.float64)
    T = torch.eye(4, dtype=torch.float64)
    T[:3, :3] = torch.tensor([[0.0, 0, 1], [-1, 0, 0], [0, -1, 0]], dtype=torch.float64)
    T[:3, 3] = torch.tensor([1.7, 0.0, 1.55], dtype=torch.float64)
    return K[None, None], T[None, None]


def test_reference_pooling_gives_each_raster_pixel_one_cell():
    cfg = DataConfig()
    for h, w in ((410, 205), (800, 400)):  # 0.25 m (non-integer ratio) and 0.128 m rasters
        for col in range(0, w, 7):
            fine = np.zeros((h, w), bool)
            fine[:, col] = True
            cells = np.nonzero(_pool_any(fine, cfg).any(axis=0))[0]
            assert cells.tolist() == [int((col + 0.5) * 100 / w)]
    with pytest.raises(ValueError, match="coarser"):
        _pool_any(np.zeros((100, 50), bool), cfg)


def test_observed_cells_drop_what_an_occluder_hides():
    cfg = DataConfig()
    K, T = _front_cam()
    covered = camera_coverage(K, T, (180, 320), cfg)[0].numpy()
    open_sky = np.zeros((180, 320), np.float32)  # depth 0: nothing in front anywhere
    assert np.array_equal(observed_cells([open_sky], K, T, cfg), covered)
    # a box 10 m ahead filling the image columns around the optical axis, from the horizon down
    # to the ground line at 10 m: v = 90 + 250 * 1.55 / (10 - 1.7) = 136.7
    depth = np.full((180, 320), 500.0, np.float32)
    depth[:137, 140:180] = 8.3  # camera z of the box face
    seen = observed_cells([depth], K, T, cfg)
    c = bev_cell_centers(cfg).numpy()
    ahead = lambda x: (np.abs(c[..., 0] - x) < 0.3) & (np.abs(c[..., 1]) < 0.3)
    assert covered[ahead(20)].all() and not seen[ahead(20)].any()  # behind the box: hidden
    assert seen[ahead(8)].all()  # in front of the box: seen
    H = ground_homography(K[0, 0], T[0, 0]).numpy()
    u = (H @ [20.0, -6.0, 1.0])[:2] / (H @ [20.0, -6.0, 1.0])[2]
    assert u[0] > 180 and seen[(np.abs(c[..., 0] - 20) < 0.3) & (np.abs(c[..., 1] + 6) < 0.3)].all()
    # a half-size depth image: K is scaled to it
    assert np.array_equal(observed_cells([open_sky[::2, ::2]], K, T, cfg), covered)

import pytest
import torch

from hgeo.data import collate


def _sample(n, t, seed=0):
    g = torch.Generator().manual_seed(seed)
    return {"images": torch.zeros(6, 3, 8, 16), "intrinsics": torch.eye(3).expand(6, 3, 3),
            "ego_SE3_cam": torch.eye(4).expand(6, 4, 4), "prior_bev": torch.zeros(4, 200, 100),
            "lanes": torch.rand(n, 11, 3, generator=g), "te_boxes": torch.rand(t, 4, generator=g),
            "te_labels": torch.arange(t), "topology_ll": torch.ones(n, n), "topology_lt": torch.ones(n, t),
            "token": ("train", "s", str(seed)), "image_hw": (900, 1600)}


def test_collate_pads_with_valid_masks():
    a, b = _sample(3, 0, 0), _sample(1, 2, 1)
    bt = collate([a, b])
    assert bt.lanes.shape == (2, 3, 11, 3) and bt.te_boxes.shape == (2, 2, 4)
    assert bt.lane_valid.tolist() == [[True] * 3, [True, False, False]]
    assert bt.te_valid.tolist() == [[False, False], [True, True]]
    assert torch.equal(bt.lanes[0], a["lanes"]) and bt.lanes[1, 1:].abs().sum() == 0
    assert bt.topology_ll.shape == (2, 3, 3) and bt.topology_ll[1].sum() == 1
    assert bt.topology_lt.shape == (2, 3, 2) and bt.topology_lt[1].sum() == 2 and bt.topology_lt[0].sum() == 0
    assert bt.te_labels.dtype == torch.int64 and bt.te_labels[1].tolist() == [0, 1]
    assert bt.tokens == [("train", "s", "0"), ("train", "s", "1")] and len(bt) == 2
    assert bt.to("cpu").images.shape == (2, 6, 3, 8, 16)


def test_collate_empty_instances_get_one_padded_row():
    bt = collate([_sample(0, 0)])
    assert bt.lanes.shape == (1, 1, 11, 3) and not bt.lane_valid.any() and not bt.te_valid.any()


def test_collate_errors():
    with pytest.raises(ValueError, match="empty"):
        collate([])
    bad = _sample(2, 1)
    bad["topology_ll"] = torch.ones(3, 3)
    with pytest.raises(ValueError, match=r"topology_ll \(3, 3\)"):
        collate([bad])
    c = _sample(1, 1)
    c["prior_bev"] = torch.zeros(3, 200, 100)
    with pytest.raises(ValueError, match="shapes differ"):
        collate([_sample(1, 1), c])


def test_drop_views_removes_image_and_prior_share():
    from hgeo.data.batch import drop_views
    samples = [_sample(2, 1, seed=k) for k in range(2)]
    for k, smp in enumerate(samples):
        smp["images"] = torch.ones(6, 3, 8, 16)
        smp["prior_cams"] = torch.arange(1, 7, dtype=torch.float32)[:, None, None, None].expand(6, 4, 20, 10) * (k + 1)
        smp["prior_bev"] = smp["prior_cams"].sum(0)
    b = collate(samples)
    assert b.prior_cams.shape == (2, 6, 4, 20, 10)
    drop = torch.zeros(2, 6, dtype=torch.bool)
    drop[0, 0] = True   # sample 0 loses camera 0 (share 1), sample 1 camera 3 (share 4 * 2)
    drop[1, 3] = True
    d = drop_views(b, drop)
    assert d.images[0, 0].sum() == 0 and d.images[0, 1:].min() == 1 and d.images[1, 3].sum() == 0
    assert torch.all(d.prior_bev[0] == 21 - 1) and torch.all(d.prior_bev[1] == 2 * (21 - 4))
    assert torch.equal(b.prior_bev, collate(samples).prior_bev)  # the input batch is not modified
    with pytest.raises(ValueError, match="bool"):
        drop_views(b, torch.zeros(2, 5, dtype=torch.bool))


def test_drop_views_refuses_a_fused_prior_it_cannot_split():
    from hgeo.data.batch import drop_views
    smp = _sample(1, 1)
    smp["prior_bev"] = torch.ones(4, 200, 100)
    with pytest.raises(ValueError, match="prior_cams"):
        drop_views(collate([smp]), torch.ones(1, 6, dtype=torch.bool))


def test_random_view_drop_rate_and_one_view_per_sample():
    from hgeo.data.batch import random_view_drop
    m = random_view_drop(4000, 0.25, torch.Generator().manual_seed(0))
    assert m.shape == (4000, 6) and m.sum(1).max() == 1
    assert 0.2 < m.any(1).float().mean() < 0.3
    assert m.any(0).all()  # every view gets dropped sometimes
    assert not random_view_drop(50, 0.0, torch.Generator().manual_seed(0)).any()
    assert torch.equal(m, random_view_drop(4000, 0.25, torch.Generator().manual_seed(0)))


def test_collate_pads_lane_groups_with_minus_one():
    a, b = {**_sample(3, 1, 0), "lane_groups": torch.tensor([0, 1, 2])}, {**_sample(1, 1, 1), "lane_groups": torch.tensor([2])}
    bt = collate([a, b])
    assert bt.lane_groups.tolist() == [[0, 1, 2], [2, -1, -1]] and bt.lane_groups.dtype == torch.int64
    assert collate([_sample(2, 1), b]).lane_groups is None  # only when every sample has them
    with pytest.raises(ValueError, match="lane_groups"):
        collate([{**a, "lane_groups": torch.tensor([0])}])


def test_half_turn_keeps_every_pixel_a_bev_point_projects_to():
    """A BEV pillar at (-x, -y, z) of the turned frame hits the pixel its (x, y, z) hit before the turn,
    the GT is turned with it, and the raster cells (a symmetric grid) map onto the turned cells."""
    from hgeo.data.batch import rotate_half_turn
    from hgeo.models.bev_encoder import project_pillars
    from hgeo.models.bev_targets import centerline_cells
    from hgeo.models.config import ModelConfig

    samples = [_sample(3, 1, seed=k) for k in range(2)]
    for k, smp in enumerate(samples):
        smp["lanes"] = (torch.rand(3, 11, 3, generator=torch.Generator().manual_seed(k)) - 0.5) * torch.tensor([80.0, 40.0, 2.0])
        yaw = torch.tensor(0.7 * k + 0.3)
        pose = torch.eye(4)  # a camera 1.5 m up, yawed, OpenCV axes (z forward, y down)
        pose[:3, :3] = torch.tensor([[torch.cos(yaw), -torch.sin(yaw), 0], [torch.sin(yaw), torch.cos(yaw), 0],
                                     [0, 0, 1.0]]) @ torch.tensor([[0, 0, 1.0], [-1.0, 0, 0], [0, -1.0, 0]])
        pose[:3, 3] = torch.tensor([1.0, 0.2, 1.5])
        smp["ego_SE3_cam"] = pose.expand(6, 4, 4).clone()
        smp["intrinsics"] = torch.tensor([[20.0, 0, 8], [0, 20.0, 4], [0, 0, 1]]).expand(6, 3, 3).clone()
        smp["prior_bev"] = torch.rand(4, 20, 10, generator=torch.Generator().manual_seed(10 + k))
    b = collate(samples)
    turn = torch.tensor([True, False])
    t = rotate_half_turn(b, turn)
    assert torch.equal(t.lanes[0, ..., :2], -b.lanes[0, ..., :2]) and torch.equal(t.lanes[0, ..., 2], b.lanes[0, ..., 2])
    assert torch.equal(t.lanes[1], b.lanes[1]) and torch.equal(t.prior_bev[1], b.prior_bev[1])
    assert torch.equal(t.prior_bev[0], b.prior_bev[0].flip(-2, -1))
    assert torch.equal(t.images, b.images) and torch.equal(t.topology_ll, b.topology_ll)
    pillars = (torch.rand(50, 4, 3, generator=torch.Generator().manual_seed(5)) - 0.5) * torch.tensor([60.0, 30.0, 4.0])
    uv0, ok0 = project_pillars(pillars, b.intrinsics, b.ego_SE3_cam, (8, 16))
    uv1, ok1 = project_pillars(pillars * torch.tensor([-1.0, -1.0, 1.0]), t.intrinsics, t.ego_SE3_cam, (8, 16))
    assert torch.allclose(uv1[0], uv0[0], atol=1e-4) and torch.equal(ok1[0], ok0[0]) and ok0[0].any()
    cfg = ModelConfig(bev_h=20, bev_w=10)
    cells0, cells1 = centerline_cells(b.lanes, b.lane_valid, cfg), centerline_cells(t.lanes, t.lane_valid, cfg)
    assert torch.equal(cells1[0], cells0[0].flip(-2, -1)) and cells0[0].sum() > 0
    assert rotate_half_turn(b, torch.zeros(2, dtype=torch.bool)) is b
    with pytest.raises(ValueError, match=r"\(2,\) bool"):
        rotate_half_turn(b, torch.ones(3, dtype=torch.bool))

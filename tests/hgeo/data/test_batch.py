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

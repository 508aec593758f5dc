"""Lane-segment targets: pedestrian crossings both ways, the targets of an annotation, the batch."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from hgeo.data.segment_batch import collate_segments
from hgeo.data.segments import crossing_area, crossing_segment, resample, segment_targets


def ring(x0, y0, length, width, n=20):
    """A closed rectangular crossing ring, ``length`` along y, ``width`` along x, arc-length resampled."""
    corners = np.array([[x0, y0, 0.1], [x0, y0 + length, 0.1], [x0 + width, y0 + length, 0.1],
                        [x0 + width, y0, 0.1], [x0, y0, 0.1]])
    return resample(corners, n)


def chamfer(a, b):
    d = np.linalg.norm(a[:, None] - b[None], axis=-1)
    return 0.5 * (d.min(1).mean() + d.min(0).mean())


def test_a_crossing_ring_becomes_its_two_long_sides_and_back():
    r = ring(20.0, -8.0, 16.0, 4.0)
    seg = crossing_segment(r)
    assert seg.shape == (3, 10, 3) and seg.dtype == np.float32
    c, left, right = seg
    # the long sides run along +y (heading 90 deg, within [-45, 135)); left is the side at smaller x
    assert np.allclose(left[[0, -1], :2], [[20, -8], [20, 8]], atol=1e-4)
    assert np.allclose(right[[0, -1], :2], [[24, -8], [24, 8]], atol=1e-4)
    assert np.allclose(c, (left + right) / 2) and np.allclose(seg[..., 2], 0.1)
    back = crossing_area(left, right)
    assert back.shape == (20, 3) and np.allclose(back[0], back[-1])
    assert chamfer(r[:-1], back[:-1]) < 0.5  # within AP_ped's tightest threshold
    with pytest.raises(ValueError, match="ring"):
        crossing_segment(np.zeros((2, 3)))


def test_targets_put_lane_segments_first_then_crossings_without_edges():
    line = np.stack([np.linspace(0, 9, 10), np.zeros(10), np.zeros(10)], 1)
    ls = {"centerline": line, "left_laneline": line + [0, 1.75, 0], "right_laneline": line - [0, 1.75, 0],
          "left_laneline_type": 1, "right_laneline_type": 2}
    ann = {"lane_segment": [ls, dict(ls, left_laneline_type=0)], "topology_lsls": [[0, 1], [0, 0]],
           "area": [{"category": 2, "points": ring(0, 0, 5, 1)}, {"category": 1, "points": ring(30, 0, 10, 3)}]}
    t = segment_targets(ann, 10)
    assert t["segments"].shape == (3, 3, 10, 3) and t["segment_labels"].tolist() == [0, 0, 1]
    assert t["left_types"].tolist() == [1, 0, 0] and t["right_types"].tolist() == [2, 2, 0]
    assert t["topology_lsls"].tolist() == [[0, 1, 0], [0, 0, 0], [0, 0, 0]]
    assert segment_targets(ann, 1)["segments"].shape[0] == 1
    with pytest.raises(ValueError, match="topology_lsls"):
        segment_targets(dict(ann, topology_lsls=[[0]]), 10)
    with pytest.raises(ValueError, match="curves"):
        segment_targets(dict(ann, lane_segment=[dict(ls, centerline=line[:5])]), 10)
    empty = segment_targets({"lane_segment": [], "area": [], "topology_lsls": []}, 10)
    assert empty["segments"].shape == (0, 3, 10, 3) and empty["topology_lsls"].shape == (0, 0)


def test_collate_pads_segments_and_keeps_the_camera_fields():
    def sample(n, name):
        return {"images": torch.zeros(6, 3, 8, 8), "intrinsics": torch.eye(3).expand(6, 3, 3),
                "ego_SE3_cam": torch.eye(4).expand(6, 4, 4), "prior_bev": torch.zeros(4, 10, 5),
                "prior_cams": torch.zeros(6, 4, 10, 5), "token": ("train", "s", name), "image_hw": (72, 128),
                "segments": torch.ones(n, 3, 10, 3), "segment_labels": torch.zeros(n, dtype=torch.int64),
                "left_types": torch.ones(n, dtype=torch.int64), "right_types": torch.ones(n, dtype=torch.int64),
                "topology_lsls": torch.ones(n, n)}

    b = collate_segments([sample(2, "a"), sample(0, "b")])
    assert b.segments.shape == (2, 2, 3, 10, 3) and b.segment_valid.tolist() == [[True, True], [False, False]]
    assert b.topology_lsls[1].sum() == 0 and b.prior_cams.shape == (2, 6, 4, 10, 5) and len(b) == 2
    assert b.tokens == [("train", "s", "a"), ("train", "s", "b")]
    bad = sample(2, "c")
    bad["topology_lsls"] = torch.ones(3, 3)
    with pytest.raises(ValueError, match="train"):
        collate_segments([bad])

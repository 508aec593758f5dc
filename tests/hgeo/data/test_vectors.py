"""Map-element targets read by the scorer's own GT rule, a perfect output scoring 1 through the
submission, and the batch of clips."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from hgeo.data.segments import resample
from hgeo.data.vector_batch import collate_vectors
from hgeo.data.vectors import VECTOR_CLASSES, closed_polyline, ego_pose, ring_points, vector_targets
from hgeo.metrics import check_submission, evaluate_vectormap
from hgeo.train.submission import submission
from hgeo.train.vector_submission import to_vector_submission

P = 20


def annotation() -> dict:
    """Two lanes side by side along x sharing a dashed laneline (one divider), a crossing ring and a
    road boundary."""
    x = np.linspace(0, 30, 10)

    def line(y):
        return np.stack([x, np.full(10, y), np.zeros(10)], 1).astype(np.float32)

    ls = [{"id": "a", "centerline": line(0.0), "left_laneline": line(1.75), "right_laneline": line(-1.75),
           "left_laneline_type": 2, "right_laneline_type": 1, "is_intersection_or_connector": False},
          {"id": "b", "centerline": line(3.5), "left_laneline": line(5.25), "right_laneline": line(1.75),
           "left_laneline_type": 1, "right_laneline_type": 2, "is_intersection_or_connector": False}]
    corners = np.array([[32, -2, 0], [32, 6, 0], [35, 6, 0], [35, -2, 0], [32, -2, 0]], np.float64)
    boundary = np.stack([np.linspace(-10, 30, 20), np.full(20, -6.0), np.zeros(20)], 1)
    return {"lane_segment": ls, "traffic_element": [], "topology_lsls": np.zeros((2, 2), np.int8),
            "topology_lste": np.zeros((2, 0), np.int8),
            "area": [{"id": "c", "category": 1, "points": resample(corners, 20).astype(np.float32)},
                     {"id": "d", "category": 2, "points": boundary.astype(np.float32)}]}


def test_targets_are_the_scorers_elements_at_a_fixed_point_count():
    t = vector_targets(annotation(), P, 100)
    labels = [VECTOR_CLASSES[i] for i in t["vector_labels"]]
    assert sorted(labels) == ["boundary", "divider", "ped_crossing"]
    assert t["vectors"].shape == (3, P, 3) and t["vectors"].dtype == np.float32
    ring = t["vectors"][labels.index("ped_crossing")]
    assert t["vector_closed"].tolist() == [name == "ped_crossing" for name in labels]
    assert len(np.unique(ring.round(4), axis=0)) == P and np.allclose(ring[0], [32, -2, 0])  # distinct, from the start
    div = t["vectors"][labels.index("divider")]
    assert np.allclose(div[:, 1], 1.75) and np.allclose(np.diff(div[:, 0]), 30 / (P - 1), atol=1e-4)
    assert vector_targets(annotation(), P, 2)["vectors"].shape == (2, P, 3)
    with pytest.raises(ValueError, match="ring"):
        ring_points(np.zeros((1, 3)), P)


def test_a_perfect_output_scores_one_and_passes_the_validation():
    ann = annotation()
    tokens = [("val", "s0", "0"), ("val", "s0", "500000")]
    gt = {t: {"annotation": ann} for t in tokens}
    tg = vector_targets(ann, P, 100)
    Q = 6
    points = torch.zeros(2, Q, P, 3)
    logits = torch.full((2, Q, 3), -9.0)
    n = len(tg["vectors"])
    points[:, :n] = torch.from_numpy(tg["vectors"])
    logits[:, torch.arange(n), torch.from_numpy(tg["vector_labels"])] = 9.0
    batch = type("B", (), {"tokens": tokens})()
    sub = submission(to_vector_submission({"vector_logits": logits, "vector_points": points}, batch, 0.5))
    check_submission(sub, tokens, "vectormap")
    frame = sub["results"][tokens[0]]["predictions"]["vectors"]
    assert len(frame) == 3
    ped = next(v for v in frame if v["category"] == "ped_crossing")
    assert ped["points"].shape == (P + 1, 3) and np.allclose(ped["points"][0], ped["points"][-1])  # closed again
    assert evaluate_vectormap(gt, sub)["mAP"] == pytest.approx(1.0)
    everything = submission(to_vector_submission({"vector_logits": logits, "vector_points": points}, batch))
    assert len(everything["results"][tokens[0]]["predictions"]["vectors"]) == Q  # the top Q of Q x 3


def test_clips_collate_sample_major_and_poses_read():
    def frame(seg, ts, n):
        return {"images": torch.zeros(6, 3, 8, 8), "intrinsics": torch.eye(3).repeat(6, 1, 1),
                "ego_SE3_cam": torch.eye(4).repeat(6, 1, 1), "prior_cams": torch.zeros(6, 4, 4, 2),
                "prior_bev": torch.zeros(4, 4, 2), "token": ("train", seg, ts), "image_hw": (8, 8),
                "ego_pose": torch.eye(4, dtype=torch.float64), "vectors": torch.ones(n, P, 3),
                "vector_labels": torch.zeros(n, dtype=torch.int64), "vector_closed": torch.zeros(n, dtype=torch.bool)}
    b = collate_vectors([[frame("a", "0", 1), frame("a", "1", 2)], [frame("b", "0", 0), frame("b", "1", 3)]])
    assert b.clip == 2 and len(b) == 4 and b.vectors.shape == (4, 3, P, 3)
    assert [t[1:] for t in b.tokens] == [("a", "0"), ("a", "1"), ("b", "0"), ("b", "1")]
    assert b.vector_valid.sum(1).tolist() == [1, 2, 0, 3] and b.ego_pose.dtype == torch.float64
    with pytest.raises(ValueError, match="one clip length"):
        collate_vectors([[frame("a", "0", 1)], [frame("b", "0", 1), frame("b", "1", 1)]])
    T = ego_pose({"pose": {"rotation": np.eye(3).tolist(), "translation": [1, 2, 3]}}, "f.json")
    assert T[:3, 3].tolist() == [1, 2, 3]
    with pytest.raises(ValueError, match="f.json: key pose"):
        ego_pose({}, "f.json")
    assert closed_polyline(np.zeros((3, 2))).shape == (4, 2)

"""A lane-segment model's submission passes the validation the oracle's passes, and scores."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from hgeo.data.segments import resample, segment_targets
from hgeo.metrics import check_submission, evaluate_lanesegment
from hgeo.metrics.oracle import oracle_submission
from hgeo.models.config import tiny_config
from hgeo.models.lanesegment import SegmentModel
from hgeo.train.segment_submission import to_segment_submission
from hgeo.train.submission import submission
from tests.hgeo.models.segment_fixtures import fake_segment_batch


def gt_frames(tokens) -> dict:
    """Lane-segment GT of the fake batch's tokens: two lane segments in a row and a crossing ring."""
    line = np.stack([np.linspace(0, 18, 10), np.zeros(10), np.zeros(10)], 1).astype(np.float32)
    ls = [{"id": f"ls{i}", "centerline": line + [20 * i, 0, 0], "left_laneline": line + [20 * i, 1.75, 0],
           "right_laneline": line + [20 * i, -1.75, 0], "left_laneline_type": 1, "right_laneline_type": 2,
           "is_intersection_or_connector": False} for i in range(2)]
    corners = np.array([[10, 5, 0], [10, 15, 0], [13, 15, 0], [13, 5, 0], [10, 5, 0]], np.float32)
    area = [{"id": "a0", "category": 1, "points": resample(corners, 20).astype(np.float32)}]
    return {tuple(t): {"annotation": {"lane_segment": ls, "area": area, "traffic_element": [],
                                      "topology_lsls": np.array([[0, 1], [0, 0]], np.int8),
                                      "topology_lste": np.zeros((2, 0), np.int8)}} for t in tokens}


@pytest.fixture(scope="module")
def model_submission():
    torch.manual_seed(0)
    cfg = tiny_config(task="lanesegment", decoder="refine", num_points=10)
    batch = fake_segment_batch()
    with torch.no_grad():
        out = SegmentModel(cfg).eval()(batch)
    out["segment_logits"][:, :4, 1] = 5.0  # four queries predict pedestrian crossings, the others lane segments
    out["segment_logits"][:, 4:, 0] = 5.0
    return batch, submission(to_segment_submission(out, batch))


def test_the_model_submission_passes_the_oracles_validation(model_submission):
    batch, sub = model_submission
    gt = gt_frames(batch.tokens)
    oracle = oracle_submission(gt, "lanesegment")
    tokens = list(gt)
    check_submission(oracle, tokens, "lanesegment")
    checked = check_submission(sub, tokens, "lanesegment")
    frame = sub["results"][tokens[0]]["predictions"]
    assert len(frame["lane_segment"]) + len(frame["area"]) == 8 and len(frame["area"]) == 4
    assert all(a["points"].shape == (20, 3) and a["category"] == 1 for a in frame["area"])
    ls = frame["lane_segment"][0]
    assert ls["centerline"].shape == ls["left_laneline"].shape == (10, 3) and ls["left_laneline_type"] in (0, 1, 2)
    assert checked[tokens[0]]["topology_lsls"].shape == (4, 4)
    assert evaluate_lanesegment(gt, oracle)["mAP"] == pytest.approx(1.0)
    metrics = evaluate_lanesegment(gt, sub)
    assert set(metrics) >= {"AP_ls", "AP_ped", "mAP", "TOP_lsls"} and all(np.isfinite(list(metrics.values())))


def test_a_perfect_model_output_scores_one():
    """The GT written back through the model's output form scores AP_ls and TOP_lsls 1; a crossing,
    through its lane-segment form and back to a ring of other sample points, at least 2/3 (it passes
    the 1.0 and 1.5 m area thresholds whatever the rings' phase)."""
    batch = fake_segment_batch()
    gt = gt_frames(batch.tokens)
    B, Q = len(batch), 5
    points = torch.zeros(B, Q, 3, 10, 3)
    logits = torch.full((B, Q, 2), -9.0)
    topo = torch.full((B, Q, Q), -9.0)
    for b, t in enumerate(batch.tokens):
        tg = segment_targets(gt[tuple(t)]["annotation"], Q)
        n = len(tg["segments"])
        points[b, :n] = torch.from_numpy(tg["segments"])
        logits[b, torch.arange(n), torch.from_numpy(tg["segment_labels"])] = 9.0
        topo[b, :n, :n] = torch.from_numpy(tg["topology_lsls"]) * 18 - 9
    out = {"segment_logits": logits, "segment_points": points, "topology_lsls": topo,
           "left_type_logits": torch.zeros(B, Q, 3), "right_type_logits": torch.zeros(B, Q, 3)}
    metrics = evaluate_lanesegment(gt, submission(to_segment_submission(out, batch, score_threshold=0.5)))
    assert metrics["AP_ls"] == pytest.approx(1.0) and metrics["AP_ped"] >= 2 / 3 - 1e-6
    assert metrics["TOP_lsls"] == pytest.approx(1.0)

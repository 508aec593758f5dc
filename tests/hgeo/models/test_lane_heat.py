"""lane_heat and lane_rescore: the BEV centerline heatmap sampled along each lane, and the confidence it gives."""

from __future__ import annotations

import pytest
import torch

from hgeo.models import TopoModel, tiny_config
from hgeo.models.bev_targets import centerline_cells
from hgeo.models.coords import to_normalized
from hgeo.models.model import lane_heat
from hgeo.train.submission import to_submission

from .conftest import straight_lane as _straight


def test_the_heat_of_a_lane_is_high_on_its_own_cells_and_low_off_them():
    cfg = tiny_config(bev_h=50, bev_w=25)
    gt = torch.stack([_straight(-20.0, 20.0, 0.0), _straight(10.0, 30.0, -12.288)])[None]  # (1, 2, 11, 3), at column centres
    cells = centerline_cells(gt, torch.ones(1, 2, dtype=torch.bool), cfg)
    logits = torch.where(cells > 0, 20.0, -20.0)  # the heatmap a perfect dense head would give
    shifted = gt.clone()
    shifted[..., 1] += 8.0  # four cells to the left: on no centerline
    lanes = torch.cat([gt, shifted], dim=1)  # (1, 4, 11, 3)
    heat = lane_heat(logits, to_normalized(lanes, cfg))
    assert heat.shape == (1, 4)
    assert (heat[0, :2] > 0.9).all(), heat
    assert (heat[0, 2:] < 0.05).all(), heat
    outside = lane_heat(logits, to_normalized(_straight(200.0, 300.0, 0.0)[None, None], cfg))
    assert float(outside) == 0.0  # beyond the grid: no centerline


def test_lane_heat_rejects_wrong_shapes():
    with pytest.raises(ValueError, match=r"\(B, Q, K, 2\|3\)"):
        lane_heat(torch.zeros(2, 10, 5), torch.zeros(2, 3, 11, 4))
    with pytest.raises(ValueError, match="bev_seg"):
        lane_heat(torch.zeros(2, 10, 5), torch.zeros(1, 3, 11, 3))


def test_rescored_confidences_are_given_in_eval_mode_and_used_by_the_submission(batch):
    torch.manual_seed(0)
    cfg = tiny_config(bev_seg=True, lane_rescore=0.5)
    model = TopoModel(cfg)
    out = model(batch)  # training mode: no rescoring, losses read lane_logits only
    assert "lane_scores" not in out and out["lane_heat"].shape == out["lane_logits"].shape
    model.eval()
    with torch.no_grad():
        out = model(batch)
    expected = out["lane_logits"].sigmoid().sqrt() * out["lane_heat"].sqrt()
    assert torch.allclose(out["lane_scores"], expected)
    sub = to_submission(out, batch)
    conf = torch.tensor([lane["confidence"] for lane in sub[tuple(batch.tokens[0])]["predictions"]["lane_centerline"]])
    assert torch.allclose(conf, out["lane_scores"][0], atol=1e-6)


def test_lane_rescore_is_off_by_default_and_checked():
    assert tiny_config().lane_rescore == 0.0
    with pytest.raises(ValueError, match="bev_seg = true"):
        tiny_config(lane_rescore=0.5)
    with pytest.raises(ValueError, match=r"\[0, 1\]"):
        tiny_config(bev_seg=True, lane_rescore=1.5)

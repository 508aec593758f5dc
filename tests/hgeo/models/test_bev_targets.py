"""centerline_cells: the BEV cells a GT centerline crosses (targets of the bev_seg loss)."""

from __future__ import annotations

import pytest
import torch

from hgeo.models import tiny_config
from hgeo.models.bev_targets import centerline_cells

from .conftest import straight_lane as _straight


def test_a_straight_lane_fills_one_column_over_its_length():
    cfg = tiny_config(bev_h=50, bev_w=25)  # 2.048 m cells over x in [-51.2, 51.2], y in [-25.6, 25.6]
    lanes = torch.stack([_straight(-20.0, 20.0, 1.0), _straight(0.0, 0.0, 0.0)])[None]
    valid = torch.tensor([[True, False]])
    cells = centerline_cells(lanes, valid, cfg)
    assert cells.shape == (1, 50, 25)
    cols = cells[0].nonzero()[:, 1].unique().tolist()
    assert cols == [12]  # y = +1 m (left of the ego) is column floor((1 - 0.5195) * 25) = 12
    rows = cells[0, :, 12].nonzero().flatten()
    # x from -20 to 20 m: rows floor((1 - u) * 50) for u = (x + 51.2) / 102.4
    assert rows.min().item() == 15 and rows.max().item() == 34 and len(rows) == 20


def test_points_outside_the_grid_are_dropped_and_frames_stay_apart():
    cfg = tiny_config(bev_h=10, bev_w=6)
    lanes = torch.stack([_straight(-200.0, 200.0, 0.0)[None], _straight(30.0, 40.0, -20.0)[None]])  # (2, 1, 11, 3)
    cells = centerline_cells(lanes, torch.ones(2, 1, dtype=torch.bool), cfg)
    assert cells[0].sum() == 10 and cells[0, :, 3].sum() == 10  # every row of the middle column, nothing else
    assert 0 < cells[1].sum() <= 2 and cells[1, :, 5].sum() == cells[1].sum()  # front right corner only


def test_empty_and_exception():
    cfg = tiny_config()
    assert centerline_cells(torch.zeros(2, 0, 11, 3), torch.zeros(2, 0, dtype=torch.bool), cfg).sum() == 0
    with pytest.raises(ValueError, match=r"\(B, N, K>=2, 3\)"):
        centerline_cells(torch.zeros(2, 3, 11, 2), torch.zeros(2, 3, dtype=torch.bool), cfg)
    with pytest.raises(ValueError, match="samples"):
        centerline_cells(torch.zeros(1, 1, 11, 3), torch.ones(1, 1, dtype=torch.bool), cfg, samples=1)


def test_bev_seg_loss_trains_the_bev_encoder():
    from hgeo.models import Criterion, HungarianMatcher, TopoModel, total_loss

    from .conftest import fake_batch

    torch.manual_seed(0)
    cfg = tiny_config(bev_seg=True)
    model = TopoModel(cfg)
    batch = fake_batch()
    out = model(batch)
    assert out["bev_seg"].shape == (2, cfg.bev_h, cfg.bev_w)
    losses = Criterion(HungarianMatcher(cfg), cfg)(out, batch)
    assert float(losses["bev_seg"].detach()) > 0
    total_loss({"bev_seg": losses["bev_seg"]}, cfg.loss_weights).backward()
    assert model.bev_seg_head.weight.grad.abs().sum() > 0
    assert model.bev_encoder.bev_query.grad.abs().sum() > 0
    off = Criterion(HungarianMatcher(tiny_config()), tiny_config())(TopoModel(tiny_config())(batch), batch)
    assert float(off["bev_seg"].detach()) == 0.0

"""BEVNeck (ModelConfig.bev_neck): residual dilated convolutions that widen each BEV cell's view."""

import dataclasses

import pytest
import torch

from hgeo.models import TopoModel
from hgeo.models.bev_neck import BEVNeck
from hgeo.models.config import tiny_config

from .conftest import fake_batch


def test_shape_and_identity_at_init():
    """A fresh neck is the identity (the last convolution of each block starts at zero)."""
    torch.manual_seed(0)
    neck = BEVNeck(16, (10, 5), 3)
    x = torch.randn(2, 50, 16)
    assert torch.equal(neck(x), x)


def test_view_widens_with_blocks():
    """With non-zero weights, a change in one cell reaches (1 + 1) + (2 + 1) + (4 + 1) = 10 cells either side."""
    torch.manual_seed(0)
    h, w = 31, 31
    neck = BEVNeck(8, (h, w), 3)
    for p in neck.parameters():  # non-zero weights everywhere, so every tap passes a signal
        torch.nn.init.normal_(p, std=0.3)
    for block in neck.blocks:  # GroupNorm's statistics span the grid: take it out to see the convolutions' reach
        block.body[1] = torch.nn.Identity()
    x = torch.zeros(1, h * w, 8)
    y = x.clone()
    y[0, 15 * w + 15] = 1.0
    diff = (neck(y) - neck(x)).abs().sum(-1).view(h, w)
    cols = torch.nonzero(diff[15] > 0).flatten()
    assert cols.min() == 15 - 10 and cols.max() == 15 + 10  # per block: a dilated 3x3, then a plain 3x3


def test_wrong_shape_names_the_grid():
    with pytest.raises(ValueError, match=r"bev must be \(B, 50, D\) for the 10x5 grid, got \(2, 49, 16\)"):
        BEVNeck(16, (10, 5), 1)(torch.randn(2, 49, 16))


def test_config_rejects_negative_blocks():
    with pytest.raises(ValueError, match="bev_neck must be >= 0"):
        tiny_config(bev_neck=-1)


@pytest.mark.parametrize("mode", ["cameras", "prior"])
def test_model_runs_and_trains_the_neck(mode):
    torch.manual_seed(0)
    cfg = tiny_config(bev_input=mode, bev_neck=2, gal=dataclasses.replace(tiny_config().gal, enabled=False))
    model = TopoModel(cfg)
    out = model(fake_batch(B=1))
    assert out["lane_points"].shape[1:] == (cfg.num_queries, cfg.num_points, 3)
    out["lane_points"].sum().backward()
    last = model.bev_neck.blocks[0].body[-1].weight
    assert last.grad is not None and last.grad.abs().sum() > 0


def test_default_model_has_no_neck():
    assert TopoModel(tiny_config()).bev_neck is None

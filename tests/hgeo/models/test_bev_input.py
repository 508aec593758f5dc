"""ModelConfig.bev_input and PriorEmbedding: the lane decoder reading the prior instead of, or beside, the cameras."""

import dataclasses

import pytest
import torch

from hgeo.models import TopoModel
from hgeo.models.bev_encoder import PriorEmbedding
from hgeo.models.config import tiny_config

from .conftest import fake_batch


class TestPriorEmbedding:
    def test_shape(self):
        cfg = tiny_config()
        out = PriorEmbedding(cfg)(torch.rand(2, 4, 200, 100))
        assert out.shape == (2, cfg.bev_h * cfg.bev_w, cfg.embed_dim)

    def test_other_prior_size_is_resampled(self):
        cfg = tiny_config()
        out = PriorEmbedding(cfg)(torch.rand(1, 4, cfg.bev_h * 4, cfg.bev_w * 4))
        assert out.shape == (1, cfg.bev_h * cfg.bev_w, cfg.embed_dim)

    def test_wrong_channels_raise_with_shape(self):
        with pytest.raises(ValueError, match=r"\(B, 4, Hp, Wp\), got \(2, 3, 200, 100\)"):
            PriorEmbedding(tiny_config())(torch.rand(2, 3, 200, 100))

    def test_rows_follow_the_prior_front_to_back(self):
        """A mark in the prior's front rows moves the features of the BEV encoder's front cells only."""
        torch.manual_seed(0)
        cfg = tiny_config()
        emb = PriorEmbedding(cfg).eval()
        empty = torch.zeros(1, 4, 200, 100)
        mark = empty.clone()
        mark[:, 0, :20, 40:60] = 1.0  # the first 20 of 200 rows: the first BEV row of 10
        diff = (emb(mark) - emb(empty)).abs().sum(-1).view(cfg.bev_h, cfg.bev_w)
        assert diff[:2].sum() > 0 and diff[3:].sum() == 0

    def test_gradcheck(self):
        cfg = tiny_config(embed_dim=4, num_heads=2, bev_h=2, bev_w=2)
        emb = PriorEmbedding(cfg).double()
        x = torch.rand(1, 4, 8, 8, dtype=torch.double, requires_grad=True) * 0.9
        assert torch.autograd.gradcheck(lambda t: emb(t), (x,), eps=1e-6, atol=1e-4)


def test_bev_input_is_validated():
    with pytest.raises(ValueError, match="bev_input must be one of 'cameras', 'prior', 'cameras\\+prior', got 'lidar'"):
        tiny_config(bev_input="lidar")


@pytest.mark.parametrize("mode", ["prior", "cameras+prior"])
def test_decoder_reads_the_prior(mode):
    torch.manual_seed(0)
    model = TopoModel(tiny_config(bev_input=mode, gal=dataclasses.replace(tiny_config().gal, enabled=False))).eval()
    batch = fake_batch(B=1)
    other = dataclasses.replace(batch, prior_bev=torch.zeros_like(batch.prior_bev))
    with torch.no_grad():
        a, b = model(batch)["lane_points"], model(other)["lane_points"]
    assert not torch.allclose(a, b)


def test_prior_only_skips_the_bev_encoder():
    """With bev_input = "prior" the BEV encoder is not run (its parameters get no gradient), and the first
    decoder layer's lanes do not depend on the images (later layers see them only through the
    traffic-element queries of the lane-TE graph)."""
    torch.manual_seed(0)
    model = TopoModel(tiny_config(bev_input="prior", gal=dataclasses.replace(tiny_config().gal, enabled=False)))
    batch = fake_batch(B=1)
    out = model(batch)
    out["lane_points"].sum().backward()
    assert all(p.grad is None for p in model.bev_encoder.parameters())
    assert model.prior_embed.net[0].weight.grad.abs().sum() > 0
    other = dataclasses.replace(batch, images=torch.randn_like(batch.images))
    with torch.no_grad():
        assert torch.allclose(model(batch)["aux"][0]["lane_points"], model(other)["aux"][0]["lane_points"])

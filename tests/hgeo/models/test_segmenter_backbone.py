"""SegmenterBackbone: a trained segmenter's UNet as the topology model's image encoder."""

from __future__ import annotations

import pytest
import torch

from hgeo.models.config import BackboneConfig
from hgeo.models.segmenter_backbone import SegmenterBackbone
from hgeo.segmenter.config import SegmenterConfig, SegModelConfig
from hgeo.segmenter.model import UNet
from hgeo.train.config import Config


def _unet() -> UNet:
    torch.manual_seed(0)
    return UNet(SegModelConfig(channels=(4, 8, 8, 8), blocks=1))


def test_shape_is_stride_four():
    bb = SegmenterBackbone(_unet(), out_dim=16, frozen=False)
    out = bb(torch.randn(3, 3, 36, 64))
    assert out.shape == (3, 16, 10, 16)  # 36 padded to 40 -> 10, 64 -> 16


def test_exception_on_bad_shape_and_keys():
    bb = SegmenterBackbone(_unet(), out_dim=16, frozen=True)
    with pytest.raises(ValueError, match=r"\(N, 3, H, W\)"):
        bb(torch.randn(2, 1, 36, 64))
    with pytest.raises(ValueError, match="1 keys for 2 images"):
        bb(torch.randn(2, 3, 36, 64), keys=["a"])


def test_frozen_unet_gets_no_gradient_and_stays_in_eval():
    bb = SegmenterBackbone(_unet(), out_dim=16, frozen=True).train()
    assert not bb.unet.training and bb.proj.training
    bb(torch.randn(2, 3, 36, 64)).sum().backward()
    assert all(p.grad is None for p in bb.unet.parameters())
    assert all(p.grad is not None for p in bb.proj.parameters())


def test_cache_returns_the_features_and_skips_the_unet():
    bb = SegmenterBackbone(_unet(), out_dim=16, frozen=True)
    calls = []
    bb.unet.features = _counting(bb.unet.features, calls)
    x = torch.rand(2, 3, 36, 64)
    first = bb(x, keys=["f0", "f1"])
    again = bb(x, keys=["f0", "f1"])
    assert len(calls) == 1 and bb.cache_size() == 2
    torch.testing.assert_close(first, again, atol=2e-3, rtol=2e-3)  # float16 storage
    torch.testing.assert_close(first, bb(x), atol=2e-3, rtol=2e-3)  # no keys: computed afresh
    x2 = x.clone()
    x2[1] = 0  # a dropped view: same key, another image -> computed, not the clean entry
    dropped = bb(x2, keys=["f0", "f1"])
    assert bb.cache_size() == 3
    assert not torch.allclose(dropped[1], first[1])


def _counting(fn, calls):
    def wrapped(*a, **k):
        calls.append(1)
        return fn(*a, **k)
    calls.clear()
    return wrapped


def test_backbone_config_validates():
    with pytest.raises(ValueError, match="segmenter:PATH"):
        BackboneConfig(init="resnet18")
    with pytest.raises(ValueError, match="cannot be frozen"):
        BackboneConfig(frozen=True)
    assert BackboneConfig(init="segmenter:a/b.pt").segmenter_path == "a/b.pt"


def test_factory_builds_the_model_from_a_segmenter_checkpoint(tmp_path):
    from hgeo.segmenter.checkpoint import save
    from hgeo.train.factory import build_model

    unet = _unet()
    seg_cfg = SegmenterConfig.from_dict({"model": {"channels": [4, 8, 8, 8], "blocks": 1}})
    save(tmp_path / "seg.pt", unet, seg_cfg, step=1, class_weights=[1.0] * unet.head.out_channels)
    cfg = Config.from_dict({"model": {"embed_dim": 16, "num_heads": 2, "backbone": {
        "init": f"segmenter:{tmp_path / 'seg.pt'}", "frozen": True}}})
    model, _, _ = build_model(cfg.model)
    assert isinstance(model.backbone, SegmenterBackbone)
    for a, b in zip(model.backbone.unet.state_dict().values(), unet.state_dict().values(), strict=True):
        torch.testing.assert_close(a, b)
    bad = Config.from_dict({"model": {"backbone": {"init": f"segmenter:{tmp_path / 'none.pt'}"}}})
    with pytest.raises(ValueError, match="model.backbone.init: no segmenter checkpoint at"):
        build_model(bad.model)


def test_topo_model_caches_per_frame_and_camera():
    from hgeo.models import TopoModel, tiny_config

    from .conftest import fake_batch

    cfg = tiny_config()
    batch = fake_batch()
    model = TopoModel(cfg, backbone=SegmenterBackbone(_unet(), cfg.embed_dim, frozen=True))
    first = model(batch)
    B, C = batch.images.shape[:2]
    assert model.backbone.cache_size() == B * C
    second = model(batch)
    assert model.backbone.cache_size() == B * C
    torch.testing.assert_close(first["lane_points"], second["lane_points"])

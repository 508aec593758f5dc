import dataclasses
from types import SimpleNamespace

import pytest
import torch

from hgeo.models import (
    Criterion,
    GALConfig,
    GCLConfig,
    HungarianMatcher,
    ModelConfig,
    TopoModel,
    loss_names,
    tiny_config,
    total_loss,
)
from hgeo.models.bev_encoder import project_pillars

from .conftest import fake_batch, make_extrinsics, make_intrinsics


def inputs_only(batch):
    """The forward may read only these four fields."""
    return SimpleNamespace(images=batch.images, intrinsics=batch.intrinsics, ego_SE3_cam=batch.ego_SE3_cam,
                           prior_bev=batch.prior_bev)


@pytest.mark.parametrize("gal,layers,gad,contrastive",
                         [(True, (1,), True, True), (True, (2,), True, True), (False, (1,), False, False),
                          (True, (1,), False, True), (False, (1,), True, False), (True, (1, 2), True, True)])
def test_forward_backward_switches(gal, layers, gad, contrastive):
    torch.manual_seed(0)
    cfg = tiny_config(gal=GALConfig(enabled=gal, layers=layers),
                      gcl=GCLConfig(gad=gad, contrastive=contrastive, proj_dim=16, score_threshold=0.0))
    model = TopoModel(cfg)
    batch = fake_batch(empty_first=(layers == (2,)))
    out = model(inputs_only(batch))
    B, Q, Qt = 2, cfg.num_queries, cfg.num_te_queries
    assert out["lane_logits"].shape == (B, Q) and out["lane_points"].shape == (B, Q, 11, 3)
    assert out["te_logits"].shape == (B, Qt, 14) and out["te_boxes"].shape == (B, Qt, 4)
    assert out["topology_ll"].shape == (B, Q, Q) and out["topology_lt"].shape == (B, Q, Qt)
    assert out["topology_ll_sim"].shape == (B, Q, Q)
    assert len(out["aux"]) == cfg.decoder_layers - 1
    assert ("center_points" in out) == gad and ("gcl_embed" in out) == contrastive
    if contrastive:
        torch.testing.assert_close(out["gcl_embed"].norm(dim=-1), torch.ones(B, Q))
    losses = Criterion(HungarianMatcher(cfg), cfg)(out, batch)
    assert tuple(losses) == loss_names(cfg)
    assert all(v.dim() == 0 and torch.isfinite(v) for v in losses.values())
    if contrastive and layers == (1,):
        assert losses["gcl"].item() > 0
    if gad:
        assert losses["center"].item() > 0
    total_loss(losses, cfg.loss_weights).backward()
    unused = [n for n, p in model.named_parameters() if p.grad is None]
    assert not unused  # every parameter takes part (DDP without find_unused_parameters)
    assert all(torch.isfinite(p.grad).all() for p in model.parameters())
    assert model.backbone.stem[0].weight.grad.abs().sum() > 0
    assert model.bev_encoder.bev_query.grad.abs().sum() > 0
    if gal:
        assert all(model.decoder.gal[str(x)].mce[0].weight.grad.abs().sum() > 0 for x in layers)


def test_projection_front_camera_centre():
    H, W = 36, 64
    pillars = torch.tensor([[[21.0, 0.0, 1.5]], [[-20.0, 0.0, 1.5]]])  # 20 m ahead of / behind CAM_FRONT
    uv, valid = project_pillars(pillars, make_intrinsics(H, W).expand(1, 6, 3, 3), make_extrinsics()[None], (H, W))
    torch.testing.assert_close(uv[0, 0, 0, 0], torch.tensor([0.5, 0.5]))
    assert valid[0, 0].tolist() == [[True], [False]]
    assert valid[0, 3, 1, 0] and not valid[0, 3, 0, 0]  # CAM_BACK sees the point behind


def test_config_validation_and_table_roundtrip():
    from hgeo.config import build

    cfg = build(ModelConfig, {"num_queries": 9, "gal": {"layers": [1, 2]}, "pillar_heights": [0, 1]}, "model", "m.toml")
    assert cfg == ModelConfig(num_queries=9, gal=GALConfig(layers=(1, 2)), pillar_heights=(0.0, 1.0))
    assert build(ModelConfig, dataclasses.asdict(cfg), "model", "m.toml") == cfg
    with pytest.raises(ValueError, match="m.toml: unknown key model.bogus"):
        build(ModelConfig, {"bogus": 1}, "model", "m.toml")
    with pytest.raises(ValueError, match="m.toml: unknown key model.gal.bogus"):
        build(ModelConfig, {"gal": {"bogus": 1}}, "model", "m.toml")
    with pytest.raises(ValueError, match="gal.layers"):
        ModelConfig(gal=GALConfig(layers=(1, 4)))
    with pytest.raises(ValueError, match="gal.attention"):
        GALConfig(attention="soft")
    with pytest.raises(ValueError, match="cross_attention"):
        ModelConfig(cross_attention="sparse")
    with pytest.raises(ValueError, match="gcl.groups"):
        GCLConfig(groups="size")


@pytest.mark.parametrize("cross,attention", [("global", "global"), ("deformable", "global"), ("global", "masked")])
def test_attention_switches_run(cross, attention):
    cfg = tiny_config(cross_attention=cross, gal=GALConfig(attention=attention))
    model = TopoModel(cfg)
    out = model(fake_batch())
    assert out["lane_points"].shape == (2, cfg.num_queries, cfg.num_points, 3)
    assert isinstance(model.decoder.layers[0].cross_attn, torch.nn.MultiheadAttention) == (cross == "global")
    # masked GAL biases each query by its distance to the occupied cells; global GAL ignores where the lanes are
    gal = model.decoder.gal["1"]
    prior = torch.zeros(1, cfg.num_prior_channels, 20, 10)
    prior[0, 0, 3, 2] = prior[0, 1, 15, 7] = prior[0, 2, 9, 5] = 1.0
    q = torch.randn(1, 3, cfg.embed_dim, generator=torch.Generator().manual_seed(0))
    pts = torch.rand(1, 3, cfg.num_points, 3, generator=torch.Generator().manual_seed(1))
    moved = gal(q, torch.zeros_like(q), pts.flip(1), prior)
    assert torch.equal(gal(q, torch.zeros_like(q), pts, prior), moved) == (attention == "global")


def test_outputs_of_a_gal_layer_come_from_the_gal_queries():
    """GAL after layer 1 of 2: that layer's logits and points (aux 0) depend on the prior."""
    torch.manual_seed(0)
    cfg = tiny_config(gal=GALConfig(layers=(1,)))
    model = TopoModel(cfg).eval()
    batch = fake_batch()
    a = model(inputs_only(batch))["aux"][0]
    from dataclasses import replace
    b = model(inputs_only(replace(batch, prior_bev=torch.zeros_like(batch.prior_bev))))["aux"][0]
    assert not torch.allclose(a["lane_logits"], b["lane_logits"])
    assert not torch.allclose(a["lane_points"], b["lane_points"])


def test_the_bev_grid_is_defined_once_in_data():
    from hgeo.config import ConfigError
    from hgeo.train.config import Config

    cfg = Config.from_dict({"data": {"bev_range": [40.0, 20.0], "prior": {"classes": ["divider", "stop_line"]}}})
    assert cfg.model.x_range == (-40.0, 40.0) and cfg.model.y_range == (-20.0, 20.0)
    assert cfg.model.num_prior_channels == 2
    assert Config.from_flat(cfg.flat()) == cfg
    with pytest.raises(ConfigError, match="model.bev_x_range"):
        Config.from_dict({"data": {"bev_range": [40.0, 20.0]}, "model": {"bev_x_range": [-51.2, 51.2]}})
    with pytest.raises(ConfigError, match="model.prior_channels"):
        Config.from_dict({"model": {"prior_channels": 3}})
    assert Config.from_dict({"model": {"prior_channels": 4, "bev_y_range": [-25.6, 25.6]}}).model == ModelConfig().resolved(
        Config.from_dict({}).data)


def test_spatial_cross_attention_masks_and_averages_hit_cameras():
    """Constant features, identity projections: each query gets mean over hit cameras of (#valid heights / Z)."""
    from hgeo.models.bev_encoder import SpatialCrossAttention

    D, Z = 4, 2
    sca = SpatialCrossAttention(D, 2, Z, 1)
    with torch.no_grad():
        sca.offsets.bias.zero_()
        for lin in (sca.value_proj, sca.out_proj):
            lin.weight.copy_(torch.eye(D))
            lin.bias.zero_()
    feats = torch.ones(1, 3, D, 5, 7)
    uv = torch.full((1, 3, 4, Z, 2), 0.5)
    valid = torch.tensor([[[[1, 1], [1, 0], [0, 0], [0, 0]],
                           [[0, 0], [1, 1], [0, 0], [0, 0]],
                           [[0, 0], [0, 0], [0, 0], [0, 1]]]], dtype=torch.bool)
    out = sca(torch.randn(1, 4, D), feats, uv, valid)
    expect = torch.tensor([1.0, (0.5 + 1.0) / 2, 0.0, 0.5])[None, :, None].expand(1, 4, D)
    torch.testing.assert_close(out, expect)


def test_forward_traces_as_one_graph_for_torch_compile():
    """`train.compile` wraps the model in torch.compile on CUDA: the forward must trace without
    graph breaks (checked with dynamo's explain on CPU; no kernels are compiled here)."""
    import torch._dynamo as dynamo

    model = TopoModel(tiny_config()).eval()
    batch = fake_batch()
    dynamo.reset()
    explanation = dynamo.explain(model)(inputs_only(batch))
    assert explanation.graph_break_count == 0, [str(r.reason) for r in explanation.break_reasons]
    assert explanation.graph_count == 1


def test_deformable_attention_samples_around_the_reference_points():
    from hgeo.models.deformable import BEVDeformableAttention

    torch.manual_seed(0)
    D, h, w = 8, 10, 6
    att = BEVDeformableAttention(D, 2, 1, 2, (h, w))
    with torch.no_grad():
        att.value_proj.bias.zero_()  # a zero feature stays zero
    value = torch.zeros(1, h * w, D)
    value[0, 2 * w + 1] = 1.0  # one non-zero BEV cell: row 2, column 1 -> u = 1 - 2.5 / 10, v = 1 - 1.5 / 6
    q = torch.randn(1, 2, D)
    refs = torch.tensor([[[[0.75, 0.75]], [[0.05, 0.05]]]])  # query 0 on the cell, query 1 far away
    out = att(q, value, refs)
    bias = att.out_proj.bias
    assert not torch.allclose(out[0, 0], bias, atol=1e-4)
    torch.testing.assert_close(out[0, 1], bias)  # nothing sampled near query 1's reference point
    out.sum().backward()
    assert att.offsets.weight.grad.abs().sum() > 0  # the offsets learn

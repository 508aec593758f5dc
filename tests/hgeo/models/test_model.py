import math
from types import SimpleNamespace

import pytest
import torch

from hgeo.models import (
    Criterion,
    GALConfig,
    GCLConfig,
    HungarianMatcher,
    LossWeights,
    ModelConfig,
    TopoModel,
    loss_names,
    parameter_counts,
    tiny_config,
    total_loss,
)
from hgeo.models.bev_encoder import project_pillars

from .conftest import fake_batch, make_extrinsics, make_intrinsics


def inputs_only(batch):
    """The forward may read only these four fields."""
    return SimpleNamespace(images=batch.images, intrinsics=batch.intrinsics, ego_SE3_cam=batch.ego_SE3_cam,
                           prior_bev=batch.prior_bev)


@pytest.mark.parametrize("gal,layer,gad,contrastive",
                         [(True, 1, True, True), (True, 2, True, True), (False, 1, False, False),
                          (True, 1, False, True), (False, 1, True, False)])
def test_forward_backward_switches(gal, layer, gad, contrastive):
    torch.manual_seed(0)
    cfg = tiny_config(gal=GALConfig(enabled=gal, layer=layer, num_occupied=32),
                      gcl=GCLConfig(gad=gad, contrastive=contrastive, proj_dim=16, score_threshold=0.0))
    model = TopoModel(cfg)
    batch = fake_batch(empty_first=(layer == 2))
    out = model(inputs_only(batch))
    B, Q, Qt = 2, cfg.num_queries, cfg.num_te_queries
    assert out["lane_logits"].shape == (B, Q) and out["lane_points"].shape == (B, Q, 11, 3)
    assert out["te_logits"].shape == (B, Qt, 14) and out["te_boxes"].shape == (B, Qt, 4)
    assert out["topology_ll"].shape == (B, Q, Q) and out["topology_lt"].shape == (B, Q, Qt)
    assert len(out["aux"]) == cfg.decoder_layers - 1
    assert ("center_points" in out) == gad and ("gcl_embed" in out) == contrastive
    if contrastive:
        torch.testing.assert_close(out["gcl_embed"].norm(dim=-1), torch.ones(B, Q))
    losses = Criterion(HungarianMatcher(cfg), cfg)(out, batch)
    assert tuple(losses) == loss_names(cfg)
    assert all(v.dim() == 0 and torch.isfinite(v) for v in losses.values())
    if contrastive and layer == 1:
        assert float(losses["gcl"]) > 0
    if gad:
        assert float(losses["center"]) > 0
    total_loss(losses, cfg.loss_weights).backward()
    unused = [n for n, p in model.named_parameters() if p.grad is None]
    assert not unused  # every parameter takes part (DDP without find_unused_parameters)
    assert all(torch.isfinite(p.grad).all() for p in model.parameters())
    assert model.backbone.stem[0].weight.grad.abs().sum() > 0
    assert model.bev_encoder.bev_query.grad.abs().sum() > 0
    if gal:
        assert model.decoder.gal.mce[0].weight.grad.abs().sum() > 0


def test_criterion_keys_and_total_loss_weights(batch):
    cfg = tiny_config(decoder_layers=3)
    out = TopoModel(cfg)(batch)
    losses = Criterion(HungarianMatcher(cfg), cfg)(out, batch)
    assert set(losses) == {"lane_cls", "lane_pts", "te_cls", "te_l1", "te_giou", "topo_ll", "topo_lt", "center", "gcl",
                           "aux0_lane_cls", "aux0_lane_pts", "aux1_lane_cls", "aux1_lane_pts"}
    fake = {k: torch.tensor(float(i + 1)) for i, k in enumerate(losses)}
    w = LossWeights(lane_cls=2.0, lane_pts=3.0, te_cls=0.0, te_l1=0.5, te_giou=1.0, topo_ll=4.0, topo_lt=0.25,
                    center=1.0, gcl=0.1, aux=0.5)
    expect = sum(v * {"lane_cls": 2.0, "lane_pts": 3.0, "te_cls": 0.0, "te_l1": 0.5, "te_giou": 1.0, "topo_ll": 4.0,
                      "topo_lt": 0.25, "center": 1.0, "gcl": 0.1}.get(k, None or 0.0) for k, v in fake.items()
                 if not k.startswith("aux"))
    expect += sum(float(v) * (2.0 if k.endswith("cls") else 3.0) * 0.5 for k, v in fake.items() if k.startswith("aux"))
    assert math.isclose(float(total_loss(fake, w)), float(expect), rel_tol=1e-6)
    assert LossWeights().center == 1.0 and LossWeights().gcl == 0.1
    with pytest.raises(KeyError):
        total_loss({"bogus": torch.tensor(1.0)}, w)


def test_perfect_prediction_has_small_point_loss(batch):
    cfg = tiny_config()
    out = TopoModel(cfg)(batch)
    out = {**out, "lane_points": torch.zeros_like(out["lane_points"]), "lane_logits": torch.zeros_like(out["lane_logits"])}
    N = batch.lanes.shape[1]
    out["lane_points"][:, :N] = batch.lanes
    losses = Criterion(HungarianMatcher(cfg), cfg)(out, batch)
    assert float(losses["lane_pts"]) < 1e-6


def test_projection_front_camera_centre():
    H, W = 36, 64
    pillars = torch.tensor([[[21.0, 0.0, 1.5]], [[-20.0, 0.0, 1.5]]])  # 20 m ahead of / behind CAM_FRONT
    uv, valid = project_pillars(pillars, make_intrinsics(H, W).expand(1, 6, 3, 3), make_extrinsics()[None], (H, W))
    torch.testing.assert_close(uv[0, 0, 0, 0], torch.tensor([0.5, 0.5]))
    assert valid[0, 0].tolist() == [[True], [False]]
    assert valid[0, 3, 1, 0] and not valid[0, 3, 0, 0]  # CAM_BACK sees the point behind


def test_config_validation_and_dict_roundtrip():
    cfg = ModelConfig()
    assert ModelConfig.from_dict(cfg.to_dict()) == cfg
    with pytest.raises(ValueError, match="unknown"):
        ModelConfig.from_dict({"bogus": 1})
    with pytest.raises(ValueError, match="unknown model.gal"):
        ModelConfig.from_dict({"gal": {"bogus": 1}})
    with pytest.raises(ValueError, match="gal.layer"):
        ModelConfig(gal=GALConfig(layer=4))
    with pytest.raises(ValueError, match="distance_unit"):
        ModelConfig(gal=GALConfig(distance_unit="feet"))


def test_gal_in_meters_runs():
    cfg = tiny_config(gal=GALConfig(distance_unit="meters", k=5.0, num_occupied=32))
    out = TopoModel(cfg)(fake_batch())
    assert torch.isfinite(out["lane_points"]).all()


def test_parameter_counts():
    counts = parameter_counts(TopoModel(tiny_config()))
    assert counts["total"] == sum(v for k, v in counts.items() if k != "total")
    assert {"backbone", "bev_encoder", "decoder", "te_head", "lt_topology", "projection"} <= set(counts)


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


def test_losses_under_bfloat16_autocast_are_float32_and_finite():
    """`train.amp` runs the forward under autocast: the criterion matches and computes its losses in
    float32 whatever dtype the outputs come in (CPU bfloat16 autocast here)."""
    cfg = tiny_config()
    model = TopoModel(cfg)
    criterion = Criterion(HungarianMatcher(cfg), cfg)
    batch = fake_batch()
    with torch.autocast("cpu", dtype=torch.bfloat16):
        outputs = model(inputs_only(batch))
    assert outputs["lane_logits"].dtype == torch.bfloat16  # autocast is really on
    losses = criterion(outputs, batch)
    assert all(v.dtype == torch.float32 and torch.isfinite(v) for v in losses.values())
    total_loss(losses, cfg.loss_weights).backward()
    grads = [p.grad for p in model.parameters() if p.grad is not None]
    assert grads and all(torch.isfinite(g).all() for g in grads)

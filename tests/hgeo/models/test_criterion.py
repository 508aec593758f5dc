import math
from types import SimpleNamespace

import pytest
import torch

from hgeo.models import (
    Criterion,
    GCLConfig,
    HungarianMatcher,
    LossWeights,
    TopoModel,
    tiny_config,
    total_loss,
)
from hgeo.models.gcl import group_lanes

from .conftest import fake_batch


def inputs_only(batch):
    return SimpleNamespace(images=batch.images, intrinsics=batch.intrinsics, ego_SE3_cam=batch.ego_SE3_cam,
                           prior_bev=batch.prior_bev)


def test_criterion_keys_and_total_loss_weights(batch):
    cfg = tiny_config(decoder_layers=3)
    out = TopoModel(cfg)(batch)
    losses = Criterion(HungarianMatcher(cfg), cfg)(out, batch)
    branches = ("o2m_lane_cls", "o2m_lane_pts", "dn_lane_cls", "dn_lane_pts")
    aux = {f"aux{k}_{n}" for k in (0, 1) for n in ("lane_cls", "lane_pts", "topo_ll", "topo_lt", *branches)}
    assert set(losses) == {"lane_cls", "lane_pts", "te_cls", "te_l1", "te_giou", "topo_ll", "topo_lt", "center",
                           "gcl", "bev_seg", *branches} | aux
    fake = {k: torch.tensor(float(i + 1)) for i, k in enumerate(losses)}
    w = LossWeights(lane_cls=2.0, lane_pts=3.0, te_cls=0.0, te_l1=0.5, te_giou=1.0, topo_ll=4.0, topo_lt=0.25,
                    alpha=1.5, beta=0.1, aux=0.5, bev_seg=0.75, o2m=2.0, dn=0.5)
    per = {"lane_cls": 2.0, "lane_pts": 3.0, "te_cls": 0.0, "te_l1": 0.5, "te_giou": 1.0, "topo_ll": 4.0,
           "topo_lt": 0.25, "center": 1.5, "gcl": 0.1, "bev_seg": 0.75, "o2m_lane_cls": 4.0, "o2m_lane_pts": 6.0,
           "dn_lane_cls": 1.0, "dn_lane_pts": 1.5}
    expect = sum(float(v) * per[k] for k, v in fake.items() if not k.startswith("aux"))
    expect += sum(float(v) * per[k.split("_", 1)[1]] * 0.5 for k, v in fake.items() if k.startswith("aux"))
    assert math.isclose(float(total_loss(fake, w)), float(expect), rel_tol=1e-6)
    assert LossWeights().alpha == 1.0 and LossWeights().beta == 0.1  # the paper's alpha (L_c) and beta (L_gcl)
    with pytest.raises(KeyError):
        total_loss({"bogus": torch.tensor(1.0)}, w)


def test_perfect_prediction_has_small_point_loss(batch):
    cfg = tiny_config()
    out = TopoModel(cfg)(batch)
    out = {**out, "lane_points": torch.zeros_like(out["lane_points"]), "lane_logits": torch.zeros_like(out["lane_logits"])}
    N = batch.lanes.shape[1]
    out["lane_points"][:, :N] = batch.lanes
    losses = Criterion(HungarianMatcher(cfg), cfg)(out, batch)
    assert losses["lane_pts"].item() < 1e-6


def test_losses_under_bfloat16_autocast_are_float32_and_close_to_float32():
    """`train.amp` runs the forward under autocast: the criterion matches and computes its losses in
    float32 whatever dtype the outputs come in (CPU bfloat16 autocast here), and they are the float32
    forward's within bfloat16's precision (measured: at most 0.3 % apart per loss, 0.04 % on the total)."""
    torch.manual_seed(0)
    cfg = tiny_config()
    model = TopoModel(cfg)
    criterion = Criterion(HungarianMatcher(cfg), cfg)
    batch = fake_batch()
    ref = model(inputs_only(batch))
    with torch.autocast("cpu", dtype=torch.bfloat16):
        outputs = model(inputs_only(batch))
    assert outputs["lane_logits"].dtype == torch.bfloat16  # autocast is really on
    torch.testing.assert_close(outputs["lane_points"].float(), ref["lane_points"], atol=1.0, rtol=0.0)  # metres
    torch.testing.assert_close(outputs["lane_logits"].float(), ref["lane_logits"], atol=0.1, rtol=0.0)
    losses, ref_losses = criterion(outputs, batch), criterion(ref, batch)
    assert all(v.dtype == torch.float32 and torch.isfinite(v) for v in losses.values())
    for k, v in losses.items():
        torch.testing.assert_close(v, ref_losses[k], rtol=0.05, atol=0.02, msg=lambda m, k=k: f"{k}: {m}")
    total, ref_total = total_loss(losses, cfg.loss_weights), total_loss(ref_losses, cfg.loss_weights)
    assert abs(float(total.detach()) - float(ref_total.detach())) <= 0.01 * float(ref_total.detach())
    total.backward()
    grads = [p.grad for p in model.parameters() if p.grad is not None]
    assert grads and all(torch.isfinite(g).all() for g in grads)


@pytest.mark.parametrize("unmatched", ["nearest_gt", "own_geometry"])
def test_gcl_with_the_batch_lane_groups_is_the_gcl_that_groups_itself(unmatched):
    """Groups computed once per frame (``Batch.lane_groups``) give the very losses of the criterion's
    own grouping; the batch's groups are not modified (``gcl.groups = "random"`` permutes a copy)."""
    from dataclasses import replace

    torch.manual_seed(0)
    cfg = tiny_config(gcl=GCLConfig(proj_dim=16, score_threshold=0.0, unmatched=unmatched))
    batch = fake_batch()
    out = TopoModel(cfg)(inputs_only(batch))
    criterion = Criterion(HungarianMatcher(cfg), cfg)
    groups = torch.stack([group_lanes(batch.lanes[b], batch.lane_valid[b], cfg.gcl) for b in range(len(batch))])
    assert {1, 2} <= set(groups.flatten().tolist())  # both straight orientations (and -1 padding)
    own, given = criterion(out, batch), criterion(out, replace(batch, lane_groups=groups.clone()))
    assert float(own["gcl"].detach()) > 0 or unmatched == "own_geometry"
    assert all(torch.equal(own[k], given[k]) for k in own)
    rnd = Criterion(HungarianMatcher(cfg), replace(cfg, gcl=replace(cfg.gcl, groups="random")))
    torch.manual_seed(1)
    a = rnd(out, batch)["gcl"]
    torch.manual_seed(1)
    kept = groups.clone()
    b = rnd(out, replace(batch, lane_groups=kept))["gcl"]
    assert torch.equal(a, b) and torch.equal(kept, groups)


def test_quality_focal_is_sigmoid_focal_on_binary_targets_and_favours_the_target_on_soft_ones():
    from hgeo.models.criterion import quality_focal, sigmoid_focal

    logits = torch.linspace(-4.0, 4.0, 9)
    binary = (torch.arange(9) % 2).float()
    assert torch.allclose(quality_focal(logits, binary, 0.25, 2.0), sigmoid_focal(logits, binary, 0.25, 2.0), rtol=1e-5)
    soft = torch.full((9,), 0.3)
    per = torch.stack([quality_focal(x[None], soft[:1], 0.25, 2.0) for x in logits])
    best = logits[per.argmin()].sigmoid()
    assert abs(float(best) - 0.3) < 0.15  # the loss is lowest where the confidence meets the quality target


def test_lane_quality_targets_follow_the_matched_lanes_distance(batch):
    cfg = tiny_config(lane_quality=1.0)
    assert tiny_config().lane_quality == 0.0  # off by default: binary targets
    with pytest.raises(ValueError, match="lane_quality"):
        tiny_config(lane_quality=-1.0)
    out = TopoModel(cfg)(batch)
    N = batch.lanes.shape[1]
    out = {**out, "lane_points": torch.zeros_like(out["lane_points"]) + 40.0}
    out["lane_points"][:, :N] = batch.lanes
    near = {**out, "lane_logits": torch.full_like(out["lane_logits"], -9.0)}
    near["lane_logits"][:, :N][batch.lane_valid.bool()] = 9.0  # confident on the exact GT lanes: quality 1
    far = {**near, "lane_points": out["lane_points"].clone()}
    far["lane_points"][:, :N] = batch.lanes + 3.0  # the same lanes 3 m off in x, y and z
    crit = Criterion(HungarianMatcher(cfg), cfg)
    exact, off = crit(near, batch)["lane_cls"], crit(far, batch)["lane_cls"]
    binary = Criterion(HungarianMatcher(tiny_config()), tiny_config())
    assert float(exact) < 0.01 and float(off) > 10 * float(exact)  # a confident lane 5.2 m off is penalised
    assert float(binary(far, batch)["lane_cls"]) < 0.01  # with binary targets it is not

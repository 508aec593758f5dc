"""The vector-map model: shapes, losses, permutation-equivalent matching, GAL on the element's points,
and the streaming memory (the BEV warp by the ego motion, query propagation, the segment check)."""

from __future__ import annotations

import math

import pytest
import torch

from hgeo.models.config import GALConfig, VectorMapConfig, tiny_config
from hgeo.models.coords import to_meters, to_normalized
from hgeo.models.criterion import loss_names, total_loss
from hgeo.models.stream_memory import QueryPropagation, ego_motion, transform_points, warp_bev
from hgeo.models.vector_criterion import VectorCriterion
from hgeo.models.vector_matcher import VectorMatcher, equivalent_orders, order_l1
from hgeo.models.vectormap import VectorMapModel

from .conftest import fake_batch

P = 20


def vm_config(streaming=False, gal=True, **kw):
    return tiny_config(task="vectormap", decoder="refine", num_points=P, gal=GALConfig(enabled=gal),
                       gcl=tiny_config().gcl.__class__(gad=False, contrastive=False, proj_dim=16),
                       vectormap=VectorMapConfig(streaming=streaming, memory_queries=4), **kw)


def pose(x=0.0, y=0.0, yaw=0.0):
    T = torch.eye(4, dtype=torch.float64)
    c, s = math.cos(yaw), math.sin(yaw)
    T[:2, :2] = torch.tensor([[c, -s], [s, c]], dtype=torch.float64)
    T[:2, 3] = torch.tensor([x, y], dtype=torch.float64)
    return T


def vm_batch(clip=1, segments=("s0", "s0")):
    """Two frames (one clip of two, or two single frames) of the fake camera batch with three map
    elements each: a divider along x, a boundary and a closed crossing ring."""
    cams = fake_batch(B=2)
    t = torch.linspace(0, 1, P)
    line = torch.stack([-20 + 30 * t, torch.full_like(t, 2.0), torch.zeros_like(t)], -1)
    ang = torch.arange(P) * 2 * math.pi / P
    ring = torch.stack([10 + 2 * torch.cos(ang), -5 + 4 * torch.sin(ang), torch.zeros_like(ang)], -1)
    vec = torch.stack([ring, line, line + torch.tensor([0.0, -8.0, 0.0])])[None].repeat(2, 1, 1, 1)
    return {"images": cams.images, "intrinsics": cams.intrinsics, "ego_SE3_cam": cams.ego_SE3_cam,
            "prior_bev": cams.prior_bev, "tokens": [("train", segments[0], "0"), ("train", segments[1], "500000")],
            "clip": clip, "ego_pose": torch.stack([pose(), pose(x=2.0)]), "vectors": vec,
            "vector_labels": torch.tensor([[0, 1, 2], [0, 1, 2]]), "vector_closed": torch.tensor([[True, False, False]] * 2),
            "vector_valid": torch.tensor([[True, True, True], [True, True, False]])}


@pytest.mark.parametrize("streaming,gal", [(False, True), (True, True), (True, False)])
def test_forward_losses_and_gradients(streaming, gal):
    torch.manual_seed(0)
    cfg = vm_config(streaming, gal)
    model, batch = VectorMapModel(cfg), vm_batch(clip=2 if streaming else 1)
    out = model(batch)
    Q = cfg.num_queries
    assert out["vector_logits"].shape == (2, Q, 3) and out["vector_points"].shape == (2, Q, P, 3)
    assert len(out["aux"]) == cfg.decoder_layers - 1 and (out["memory"] is None) != streaming
    losses = VectorCriterion(VectorMatcher(cfg), cfg)(out, batch)
    assert tuple(losses) == loss_names(cfg) and all(torch.isfinite(v) and v > 0 for v in losses.values())
    total_loss(losses, cfg.loss_weights).backward()
    dead = [n for n, p in model.named_parameters() if p.requires_grad and p.grad is None]
    assert not dead, dead


def test_matching_ignores_point_order_and_the_start_of_a_ring():
    cfg = vm_config()
    b = vm_batch()
    gt, closed = b["vectors"][:1], b["vector_closed"][:1]
    moved = gt.clone()
    moved[0, 0] = gt[0, 0].roll(7, 0).flip(0)  # the ring from another start point, the other way round
    moved[0, 1] = gt[0, 1].flip(0)  # the divider backwards
    d, _ = order_l1(to_normalized(moved, cfg), to_normalized(gt, cfg), closed)
    assert torch.allclose(d.diagonal(dim1=1, dim2=2), torch.zeros(1, 3), atol=1e-6)
    rolled = gt.clone()
    rolled[0, 1] = gt[0, 1].roll(7, 0)  # an open line has no such freedom
    d2, _ = order_l1(to_normalized(rolled, cfg), to_normalized(gt, cfg), closed)
    assert d2[0, 1, 1] > 0.05
    assert equivalent_orders(gt, closed).shape == (1, 3, 2 * P, P, 3)
    logits = torch.zeros(1, 3, 3)
    m = VectorMatcher(cfg).match(logits, moved.flip(1), gt, b["vector_labels"][:1], closed, b["vector_valid"][:1])
    assert m[0][0].tolist() == [0, 1, 2] and m[0][1].tolist() == [2, 1, 0]
    with pytest.raises(ValueError, match="alike"):
        order_l1(gt, gt[:, :, :5], closed)


def test_gal_distance_mask_reads_every_point_of_the_element():
    torch.manual_seed(0)
    cfg = vm_config(gal=True)
    model = VectorMapModel(cfg).eval()
    seen = []
    model.decoder.gal["1"].register_forward_hook(lambda m, args, out: seen.append(args[2].clone()))
    with torch.no_grad():
        model(vm_batch())
    assert seen and seen[0].shape == (2, cfg.num_queries, P, 3)


def test_a_forward_motion_moves_a_feature_back_by_the_expected_cells():
    """A static feature in row i of the previous grid lies in row i + 1 after the ego drives one cell
    length forward; one cell width to the left moves it one column right; turning 180 degrees about the
    ego origin mirrors the grid."""
    cfg = vm_config()
    h, w = cfg.bev_h, cfg.bev_w
    dx = (cfg.x_range[1] - cfg.x_range[0]) / h
    dy = (cfg.y_range[1] - cfg.y_range[0]) / w
    prev = torch.zeros(1, 1, h, w)
    prev[0, 0, 4, 3] = 1.0
    for cur, cell in ((pose(x=dx), (5, 3)), (pose(y=dy), (4, 4)), (pose(x=2 * dx, y=-dy), (6, 2)),
                      (pose(yaw=math.pi), (h - 1 - 4, w - 1 - 3))):
        warped, valid = warp_bev(prev, ego_motion(pose()[None], cur[None]), cfg)
        peak = divmod(int(warped.flatten().argmax()), w)
        assert peak == cell and float(warped.max()) == pytest.approx(1.0, abs=1e-4), (cur, peak)
    warped, valid = warp_bev(prev, ego_motion(pose()[None], pose(x=dx)[None]), cfg)
    assert valid[0, 0, 0].sum() == 0 and valid[0, 0, 1:].all()  # the new front row comes from outside
    with pytest.raises(ValueError, match="prev must be"):
        warp_bev(torch.zeros(1, 1, 3, 3), torch.eye(4)[None], cfg)


def test_propagated_queries_carry_their_points_by_the_ego_motion():
    torch.manual_seed(0)
    cfg = vm_config(streaming=True)
    prop = QueryPropagation(cfg)
    q = torch.randn(1, cfg.num_queries, cfg.embed_dim)
    scores = torch.linspace(0, 1, cfg.num_queries)[None]
    pts = to_normalized(torch.tensor([5.0, 1.0, 0.0]).expand(1, cfg.num_queries, P, 3).clone(), cfg)
    motion = ego_motion(pose()[None], pose(x=3.0, yaw=math.pi / 2)[None])
    mq, mp = prop(q, scores, pts, motion)
    assert mq.shape == (1, 4, cfg.embed_dim) and mp.shape == (1, 4, P, 3)
    # (5, 1) seen from an ego 3 m ahead, turned left by 90 degrees: (1, -2)
    assert torch.allclose(to_meters(mp, cfg)[0, :, :, :2], torch.tensor([1.0, -2.0]).expand(4, P, 2), atol=1e-4)
    assert torch.allclose(transform_points(torch.tensor([[[5.0, 1.0, 0.0]]]), motion), torch.tensor([[[1.0, -2.0, 0.0]]]),
                          atol=1e-5)


def test_the_memory_of_another_segment_is_not_used():
    """The second frame of a clip reads the first frame's memory only when both are of one segment; a
    memory passed into the next call works the same way."""
    torch.manual_seed(0)
    cfg = vm_config(streaming=True)
    model = VectorMapModel(cfg).eval()
    with torch.no_grad():
        same = model(vm_batch(clip=2))
        other = model(vm_batch(clip=2, segments=("s0", "s1")))
        single = {**vm_batch(clip=1), "clip": 1}
        first = model(single)
        carried = model(single, memory=first["memory"])
        elsewhere = model({**vm_batch(clip=1, segments=("s1", "s1")), "clip": 1}, memory=first["memory"])
        fresh = model({**vm_batch(clip=1, segments=("s1", "s1")), "clip": 1})
    assert torch.allclose(same["vector_logits"][0], other["vector_logits"][0])
    assert not torch.allclose(same["vector_logits"][1], other["vector_logits"][1])
    assert not torch.allclose(carried["vector_logits"], first["vector_logits"])
    assert torch.allclose(elsewhere["vector_logits"], fresh["vector_logits"])
    assert carried["memory"]["segments"] == [("train", "s0")] * 2


def test_config_rejects_what_the_vector_map_model_cannot_do():
    with pytest.raises(ValueError, match="decoder = 'refine'"):
        tiny_config(task="vectormap", gcl=tiny_config().gcl.__class__(gad=False, contrastive=False))
    with pytest.raises(ValueError, match="gcl.gad"):
        tiny_config(task="vectormap", decoder="refine")
    with pytest.raises(ValueError, match="clip_frames"):
        VectorMapConfig(streaming=True, clip_frames=1)
    with pytest.raises(ValueError, match="memory_queries"):
        vm_config(streaming=True, num_queries=2)
    with pytest.raises(ValueError, match="VectorMapModel"):
        VectorMapModel(tiny_config())

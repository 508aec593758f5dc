"""The lane-segment model: shapes, losses, the lane attention's references and the switches."""

from __future__ import annotations

import pytest
import torch

from hgeo.models.config import GALConfig, GCLConfig, LaneSegmentConfig, tiny_config
from hgeo.models.coords import to_normalized
from hgeo.models.criterion import loss_names, total_loss
from hgeo.models.deformable import BEVDeformableAttention
from hgeo.models.lanesegment import SegmentModel
from hgeo.models.segment_criterion import SegmentCriterion
from hgeo.models.segment_matcher import SegmentMatcher, segment_l1

from .segment_fixtures import fake_segment_batch


def segment_config(**kw):
    return tiny_config(task="lanesegment", decoder="refine", num_points=10, **kw)


@pytest.mark.parametrize("gal,gad,geometric", [(True, True, True), (False, False, False), (True, False, True)])
def test_forward_losses_and_gradients(gal, gad, geometric):
    torch.manual_seed(0)
    cfg = segment_config(gal=GALConfig(enabled=gal), gcl=GCLConfig(gad=gad, contrastive=gad, proj_dim=16),
                         lanesegment=LaneSegmentConfig(geometric_topology=geometric))
    model, batch = SegmentModel(cfg), fake_segment_batch()
    out = model(batch)
    B, Q = 2, cfg.num_queries
    assert out["segment_logits"].shape == (B, Q, 2) and out["segment_points"].shape == (B, Q, 3, 10, 3)
    assert out["left_type_logits"].shape == out["right_type_logits"].shape == (B, Q, 3)
    assert out["topology_lsls"].shape == (B, Q, Q) and len(out["aux"]) == cfg.decoder_layers - 1
    # the boundaries are symmetric about the centerline (LaneSegNet: c + o and c - o)
    c, left, right = out["segment_points"].unbind(2)
    assert torch.allclose((left + right) / 2, c, atol=1e-5)
    if not geometric:
        assert torch.equal(out["topology_lsls"], out["topology_lsls_sim"])
    losses = SegmentCriterion(SegmentMatcher(cfg), cfg)(out, batch)
    assert tuple(losses) == loss_names(cfg)
    assert all(torch.isfinite(v) for v in losses.values())
    assert all(float(losses[k].detach()) > 0 for k in ("ls_category", "ls_centerline", "ls_boundary", "ls_line_type"))
    total_loss(losses, cfg.loss_weights).backward()
    dead = [n for n, p in model.named_parameters() if p.requires_grad and p.grad is None]
    assert not [n for n in dead if n.startswith("decoder.")], dead


def test_lane_attention_starts_on_the_one_reference_and_then_follows_the_boundaries():
    """Identical init: every boundary reference of layer 1 is the query's learned reference; layer 2
    samples around the boundary points (0, 3, 6, 9 of the left, then of the right boundary) that
    layer 1 predicted."""
    torch.manual_seed(0)
    cfg = segment_config(gal=GALConfig(enabled=False))
    model, batch = SegmentModel(cfg).eval(), fake_segment_batch()
    seen = []
    for layer in model.decoder.layers:
        layer.cross_attn.register_forward_hook(lambda m, args, out: seen.append(args[2].clone()))
    with torch.no_grad():
        out = model(batch)
    first, second = seen
    ref = torch.sigmoid(model.decoder.ref)[None, :, None, :2]
    assert first.shape == (2, cfg.num_queries, 8, 2) and torch.allclose(first, ref.expand_as(first))
    prev = out["aux"][0]["segment_points"]  # metres
    want = torch.cat([prev[:, :, 1, [0, 3, 6, 9], :2], prev[:, :, 2, [0, 3, 6, 9], :2]], 2)
    assert torch.allclose(second, to_normalized(want, cfg).clamp(1e-3, 1 - 1e-3), atol=1e-5)


def test_heads_to_regions_give_each_head_its_share_of_the_references():
    att = BEVDeformableAttention(8, 4, 8, 2, (5, 5), regions=True)
    assert att.region.tolist() == [[0, 1], [2, 3], [4, 5], [6, 7]]
    assert att.offsets.out_features == 4 * 2 * 2 * 2
    # a head samples only around its own references: moving reference 7 changes only head 3's values
    q, v = torch.randn(1, 1, 8), torch.randn(1, 25, 8)
    refs = torch.full((1, 1, 8, 2), 0.5)
    moved = refs.clone()
    moved[0, 0, 7] = torch.tensor([0.1, 0.9])
    att.out_proj = torch.nn.Identity()
    a, b = att(q, v, refs), att(q, v, moved)
    assert torch.allclose(a[..., :6], b[..., :6]) and not torch.allclose(a[..., 6:], b[..., 6:])
    with pytest.raises(ValueError, match="divide"):
        BEVDeformableAttention(8, 4, 6, 2, (5, 5), regions=True)


def test_matcher_pairs_each_segment_with_its_own_copy():
    cfg = segment_config()
    batch = fake_segment_batch()
    gt = batch.segments
    logits = torch.zeros(2, 3, 2)
    m = SegmentMatcher(cfg).match(logits, gt.flip(1), gt, batch.segment_labels, batch.segment_valid)
    assert m[1][0].tolist() == [0, 1, 2] and m[1][1].tolist() == [2, 1, 0]
    assert m[0][1].tolist() in ([0, 1], [1, 0]) and len(m[0][0]) == 2
    assert segment_l1(gt, gt).diagonal(dim1=1, dim2=2).abs().max() == 0
    with pytest.raises(ValueError, match="alike"):
        segment_l1(gt, gt[:, :, :2])


def test_config_rejects_what_the_lane_segment_model_cannot_do():
    with pytest.raises(ValueError, match="num_points = 10"):
        tiny_config(task="lanesegment", decoder="refine")
    with pytest.raises(ValueError, match="decoder = 'refine'"):
        tiny_config(task="lanesegment", num_points=10)
    with pytest.raises(ValueError, match="bev_seg"):
        segment_config(bev_seg=True)
    with pytest.raises(ValueError, match="task must be"):
        tiny_config(task="lanes")
    with pytest.raises(ValueError, match="boundary_points"):
        LaneSegmentConfig(boundary_points=(0, 10))
    with pytest.raises(ValueError, match="SegmentModel"):
        SegmentModel(tiny_config())

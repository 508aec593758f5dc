"""The lane decoder's reference schemes, query seeding and the one-to-many branch."""

import dataclasses

import pytest
import torch

from hgeo.models import (
    Criterion,
    GALConfig,
    GCLConfig,
    HungarianMatcher,
    TopoModel,
    loss_names,
    tiny_config,
    total_loss,
)
from hgeo.models.config import OneToManyConfig
from hgeo.models.decoder import group_mask, seeds_to_cells, topk_seeds

from .conftest import fake_batch


@pytest.mark.parametrize("gal,gad", [(False, False), (True, False), (False, True), (True, True)])
def test_refine_decoder_forward_backward(gal, gad):
    torch.manual_seed(0)
    cfg = tiny_config(decoder="refine", decoder_layers=3, gal=GALConfig(enabled=gal),
                      gcl=GCLConfig(gad=gad, contrastive=gad, proj_dim=16, score_threshold=0.0))
    model = TopoModel(cfg)
    batch = fake_batch()
    out = model(batch)
    assert out["lane_points"].shape == (2, cfg.num_queries, 11, 3) and len(out["aux"]) == 2
    losses = Criterion(HungarianMatcher(cfg), cfg)(out, batch)
    assert set(losses) == set(loss_names(cfg))
    total_loss(losses, cfg.loss_weights).backward()
    # every layer's regression head is trained through its own points
    first = model.decoder.gad[0].ins if gad else model.decoder.reg[0]
    assert first[-1].weight.grad is not None and first[-1].weight.grad.abs().sum() > 0


def test_refine_first_layer_starts_from_one_point_per_query():
    """Identical init: at layer 1 every point of a query sits on its one reference, so with a zero
    regression the first layer's points all equal the reference."""
    torch.manual_seed(0)
    cfg = tiny_config(decoder="refine", decoder_layers=2, gal=GALConfig(enabled=False),
                      gcl=GCLConfig(gad=False, contrastive=False))
    model = TopoModel(cfg)
    for reg in model.decoder.reg:
        torch.nn.init.zeros_(reg[-1].weight)
        torch.nn.init.zeros_(reg[-1].bias)
    out = model(fake_batch())
    pts = out["aux"][0]["lane_points"]  # layer 1, metres
    assert torch.allclose(pts, pts[:, :, :1].expand_as(pts), atol=1e-4)
    assert torch.allclose(out["lane_points"], pts, atol=1e-4)  # zero offsets keep the points where they are


def test_refine_points_follow_the_previous_layer():
    """Layer l's points are offsets (inverse-sigmoid space) of layer l-1's detached points: no gradient
    flows from the last layer's loss into the first layer's head."""
    torch.manual_seed(0)
    cfg = tiny_config(decoder="refine", decoder_layers=2, gal=GALConfig(enabled=False),
                      gcl=GCLConfig(gad=False, contrastive=False))
    model = TopoModel(cfg)
    out = model(fake_batch())
    out["lane_points"].sum().backward()
    assert model.decoder.reg[0][-1].weight.grad is None or model.decoder.reg[0][-1].weight.grad.abs().sum() == 0
    assert model.decoder.reg[1][-1].weight.grad.abs().sum() > 0


def test_topk_seeds_picks_local_maxima_in_cell_centres():
    h, w = 8, 4
    heat = torch.full((1, h, w), -5.0)
    heat[0, 1, 2], heat[0, 1, 3], heat[0, 6, 0] = 3.0, 2.5, 2.0  # (1, 3) is no maximum: its neighbour is higher
    seeds = topk_seeds(heat, 2)
    cells = seeds_to_cells(seeds, h, w)[0].tolist()
    assert cells == [1 * w + 2, 6 * w + 0]
    assert torch.allclose(seeds[0, 0], torch.tensor([1 - 1.5 / h, 1 - 2.5 / w]))
    with pytest.raises(ValueError, match="heatmap"):
        topk_seeds(heat, h * w + 1)


def test_bev_topk_query_init_needs_the_heatmap_and_seeds_the_references():
    with pytest.raises(ValueError, match="bev_seg"):
        tiny_config(query_init="bev_topk")
    torch.manual_seed(0)
    cfg = tiny_config(decoder="refine", query_init="bev_topk", bev_seg=True, gal=GALConfig(enabled=False),
                      gcl=GCLConfig(gad=False, contrastive=False))
    model = TopoModel(cfg)
    batch = fake_batch()
    out = model(batch)
    losses = Criterion(HungarianMatcher(cfg), cfg)(out, batch)
    assert losses["bev_seg"].item() > 0
    total_loss(losses, cfg.loss_weights).backward()
    assert model.decoder.seed_content.weight.grad.abs().sum() > 0


def test_bev_topk_warm_up_keeps_the_learned_references_until_its_step():
    with pytest.raises(ValueError, match="query_init_after"):
        tiny_config(query_init_after=100)
    torch.manual_seed(0)
    cfg = tiny_config(decoder="refine", query_init="bev_topk", bev_seg=True, query_init_after=5,
                      gal=GALConfig(enabled=False), gcl=GCLConfig(gad=False, contrastive=False))
    model = TopoModel(cfg).eval()
    plain = TopoModel(dataclasses.replace(cfg, query_init="learned", query_init_after=0)).eval()
    plain.load_state_dict({k: v for k, v in model.state_dict().items() if k != "seeding"}, strict=False)
    batch = fake_batch()
    with torch.no_grad():
        warm = model(batch)["lane_points"]
        assert torch.equal(warm, plain(batch)["lane_points"])  # during the warm-up: the learned references
        model.start_seeding(4)
        assert torch.equal(model(batch)["lane_points"], warm)
        model.start_seeding(5)
        seeded = model(batch)["lane_points"]
    assert not torch.equal(seeded, warm)
    assert bool(model.state_dict()["seeding"])  # saved with the checkpoint: an evaluated model seeds too


def test_group_mask_is_block_diagonal():
    assert group_mask((3,)) is None
    m = group_mask((2, 3))
    assert m.shape == (5, 5) and not m[:2, :2].any() and not m[2:, 2:].any() and m[:2, 2:].all() and m[2:, :2].all()


def test_one_to_many_branch_is_training_only_and_kept_apart():
    torch.manual_seed(0)
    base = {"decoder": "refine", "gal": GALConfig(enabled=False), "gcl": GCLConfig(gad=False, contrastive=False)}
    cfg = tiny_config(one_to_many=OneToManyConfig(queries=12, repeats=3), **base)
    model = TopoModel(cfg)
    batch = fake_batch()
    out = model(batch)
    assert out["o2m_logits"].shape == (2, 12) and out["o2m_points"].shape == (2, 12, 11, 3)
    assert out["lane_logits"].shape == (2, cfg.num_queries) and "o2m_logits" in out["aux"][0]
    losses = Criterion(HungarianMatcher(cfg), cfg)(out, batch)
    assert losses["o2m_lane_pts"].item() > 0 and losses["aux0_o2m_lane_cls"].item() > 0
    # the one-to-one outputs do not depend on the one-to-many queries (block-diagonal self-attention)
    model.eval()
    with torch.no_grad():
        ref = model(batch)
        model.decoder.query[cfg.num_queries:] += 5.0
        moved = model(batch)
    assert "o2m_logits" not in ref
    torch.testing.assert_close(ref["lane_points"], moved["lane_points"])
    # without the branch its losses are zero
    plain = tiny_config(**base)
    out = TopoModel(plain)(batch)
    losses = Criterion(HungarianMatcher(plain), plain)(out, batch)
    assert losses["o2m_lane_cls"].item() == 0 and losses["o2m_lane_pts"].item() == 0


def test_denoising_queries_reconstruct_their_own_lanes():
    from hgeo.models.config import DenoiseConfig
    from hgeo.models.denoising import noised_lanes

    with pytest.raises(ValueError, match="refine"):
        tiny_config(denoise=DenoiseConfig(groups=2))
    torch.manual_seed(0)
    cfg = tiny_config(decoder="refine", denoise=DenoiseConfig(groups=2, flip=0.3), gal=GALConfig(enabled=False),
                      gcl=GCLConfig(gad=False, contrastive=False))
    batch = fake_batch()
    B, N = batch.lanes.shape[:2]
    dn = noised_lanes(batch.lanes, batch.lane_valid, cfg.denoise, cfg, torch.Generator().manual_seed(0))
    assert dn.refs.shape == (B, 2 * N, 11, 3) and dn.gt_index.tolist() == list(range(N)) * 2
    assert not (dn.positive & ~dn.valid).any()
    noiseless = noised_lanes(batch.lanes, batch.lane_valid, DenoiseConfig(groups=1, shift=0, scale=0, jitter=0, flip=0),
                             cfg)
    from hgeo.models.coords import to_meters
    v = batch.lane_valid
    torch.testing.assert_close(to_meters(noiseless.refs, cfg)[v], batch.lanes[v].float(), atol=1e-3, rtol=0)
    model = TopoModel(cfg)
    out = model(batch, denoise=dn)
    assert out["dn_points"].shape == (B, 2 * N, 11, 3) and out["lane_logits"].shape == (B, cfg.num_queries)
    losses = Criterion(HungarianMatcher(cfg), cfg)(out, batch)
    assert set(losses) == set(loss_names(cfg)) and losses["dn_lane_pts"].item() > 0
    total_loss(losses, cfg.loss_weights).backward()
    assert model.decoder.dn_label.weight.grad.abs().sum() > 0
    # the matched queries never see the denoising ones
    model.eval()
    with torch.no_grad():
        a = model(batch)["lane_points"]
        b = model(batch, denoise=dn)["lane_points"]
    torch.testing.assert_close(a, b)

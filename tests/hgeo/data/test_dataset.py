"""OpenLaneDataset on a freshly generated tiny rendered dataset (real SUMO + Mitsuba, low resolution)."""

import subprocess
import sys
from pathlib import Path

import pytest
import torch

from hgeo.data import DataConfig, OpenLaneDataset, PriorConfig, collate
from hgeo.data.ipm import ipm_range_mask
from hgeo.data.priors import miou
from hgeo.prior_score import compute, iou_counts

ROOT = Path(__file__).resolve().parents[3]
pytest.importorskip("mitsuba")


def _generate(tmp: Path, name: str, extra: str = "") -> Path:
    preset = (ROOT / "simdata/scenes/tiny.toml").read_text()
    preset = preset.replace("enabled = false", "enabled = true").replace("resolution_scale = 0.25", "resolution_scale = 1.0")
    preset = preset.replace("crosswalks = true", "crosswalks = true\n" + extra)
    preset += "\n[rig]\nimage_size = [640, 360]\n"
    (tmp / f"{name}.toml").write_text(preset)
    out = tmp / name
    exe = Path(sys.executable).parent / "simdata"
    subprocess.run([str(exe), "generate", str(tmp / f"{name}.toml"), "--out", str(out), "--frames", "2",
                    "--segments", "1", "--seed", "1", "--split", "train"], check=True, capture_output=True)
    return out


@pytest.fixture(scope="module")
def flat(tmp_path_factory):
    return _generate(tmp_path_factory.mktemp("hd"), "flat")


def test_sample_and_batch_shapes(flat):
    cfg = DataConfig(image_size=(160, 96), prior=PriorConfig(source="gt"))
    ds = OpenLaneDataset(flat, "train", cfg)
    assert len(ds) == 2
    s = ds[0]
    assert s["images"].shape == (6, 3, 96, 160) and s["intrinsics"].shape == (6, 3, 3)
    assert torch.isclose(s["intrinsics"][0, 0, 2], torch.tensor(80.0))  # cx scaled 160 -> 80
    assert s["prior_bev"].shape == (4, 200, 100)
    n, t = s["lanes"].shape[0], s["te_boxes"].shape[0]
    assert n > 0 and s["lanes"].shape[1:] == (11, 3)
    assert s["topology_ll"].shape == (n, n) and s["topology_lt"].shape == (n, t)
    assert (s["te_boxes"] >= 0).all() and (s["te_boxes"] <= 1).all()
    b = collate([ds[0], ds[1]])
    assert b.images.shape == (2, 6, 3, 96, 160) and b.prior_bev.shape == (2, 4, 200, 100)
    assert b.prior_bev.min() >= 0 and b.prior_cams.shape == (2, 6, 4, 200, 100)
    assert torch.allclose(b.prior_bev, b.prior_cams.sum(1))  # the per-camera shares sum to the prior (Eq. 1)
    assert b.prior_bev[:, :, ~ipm_range_mask(cfg)].sum() == 0


def test_prior_control_zero_and_shuffle(flat):
    base = DataConfig(image_size=(32, 18), prior=PriorConfig(source="gt"))
    own = OpenLaneDataset(flat, "train", base)
    assert own.control_index(0) == 1 and own.control_index(1) == 0  # a derangement of the two frames
    shuffled = OpenLaneDataset(flat, "train", DataConfig(image_size=(32, 18), prior=PriorConfig(source="gt", control="shuffle")))
    zero = OpenLaneDataset(flat, "train", DataConfig(image_size=(32, 18), prior=PriorConfig(source="gt", control="zero")))
    assert own[1]["prior_bev"].sum() > 0
    assert torch.equal(shuffled[0]["prior_bev"], own[1]["prior_bev"])
    assert torch.equal(shuffled[0]["lanes"], own[0]["lanes"])  # only the prior moves
    assert zero[0]["prior_bev"].sum() == 0 and zero[0]["prior_cams"].sum() == 0
    with pytest.raises(ValueError, match="prior.control"):
        PriorConfig(control="swap")


def test_gt_prior_matches_bev_raster_on_flat_ground(flat, tmp_path):
    cfg = DataConfig(prior=PriorConfig(source="gt"))
    res = compute(flat, cfg, out=tmp_path, write_cache=True)
    print("flat gt IoU", res["iou"])
    assert (tmp_path / "prior_compare.png").exists()
    assert any((flat / "train").glob("*/prior/*.npz"))
    # Scored on the camera-covered cells of the IPM range against the rendered marking footprints
    # (bev/{ts}.png). Measured on one machine: divider 0.90, road_boundary 0.83 (0.65 when the kerb is
    # projected as paint: data.ipm_foot_classes = [], docs/hgeo_design.md, "IPM accuracy"). The
    # floors leave room for another CPU's rendering and float rounding.
    assert res["iou"]["divider"] >= 0.75
    assert res["iou"]["road_boundary"] >= 0.7
    # with the rendered depth, cells hidden behind vehicles drop out of the score: never worse
    assert res["iou_observed"]["divider"] >= res["iou"]["divider"] - 0.02


def test_cache_round_trip(flat):
    cfg = DataConfig(prior=PriorConfig(source="gt"))
    compute(flat, cfg, write_cache=True, log=lambda *_: None)
    ds = OpenLaneDataset(flat, "train", cfg, with_images=False)
    assert torch.allclose(ds.prior(0), ds.compute_prior(0), atol=1e-3)


def test_noisy_prior_is_seeded_and_lowers_iou(flat):
    gt = OpenLaneDataset(flat, "train", DataConfig(prior=PriorConfig(source="gt")), with_images=False)
    noisy = lambda seed, tgt: OpenLaneDataset(
        flat, "train", DataConfig(prior=PriorConfig(source="noisy", seed=seed, target_miou=tgt, cache=False)),
        with_images=False)
    a, b, c = noisy(0, 0.6).compute_prior(0), noisy(0, 0.6).compute_prior(0), noisy(1, 0.6).compute_prior(0)
    assert torch.equal(a, b) and not torch.equal(a, c)
    maps_gt = gt.perspective(0)[0] > 0.5
    ious = []
    for tgt in (0.9, 0.6, 0.3):
        maps = noisy(0, tgt).perspective(0)[0] > 0.5
        ious.append(miou(maps, maps_gt))
    assert ious[0] > ious[1] > ious[2]
    assert abs(ious[1] - 0.6) < 0.15
    bev_gt = gt.compute_prior(0).numpy() > 0.5
    mask = ipm_range_mask(gt.cfg).numpy()
    i1, u1 = iou_counts(a.numpy() > 0.5, bev_gt, mask)
    assert i1[0] / u1[0] < 0.95


def test_noisy_prior_of_a_second_load_is_the_first_ones(flat):
    """The dataset keeps each frame's noisy-prior strength: a second load degrades once, with the same maps."""
    cfg = DataConfig(prior=PriorConfig(source="noisy", cache=False))
    ds = OpenLaneDataset(flat, "train", cfg, with_images=False)
    first = ds.compute_prior_cams(0)
    assert len(ds._strengths) == 1
    assert torch.equal(ds.compute_prior_cams(0), first)
    assert torch.equal(OpenLaneDataset(flat, "train", cfg, with_images=False).compute_prior_cams(0), first)
    assert ds.uncached_priors() == len(ds)
    assert OpenLaneDataset(flat, "train", DataConfig(prior=PriorConfig(source="none")), with_images=False
                           ).uncached_priors() == 0

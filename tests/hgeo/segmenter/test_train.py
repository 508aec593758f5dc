"""The segmenter on a freshly rendered tiny dataset (real SUMO + Mitsuba at 128x72): a few training
steps, eval, the learned prior and its cache, and the one-line error paths; the class weights."""

from __future__ import annotations

import json
import tomllib
from pathlib import Path

import numpy as np
import pytest
import torch

from hgeo.cli import main
from hgeo.segmenter.config import SEG_CLASSES, SegmenterConfig
from hgeo.segmenter.train import class_weights

ROOT = Path(__file__).resolve().parents[3]
SCENE = ROOT / "configs" / "overfit_scene.toml"  # 128x72, 1 spp
TINY = """
[model]
image_size = [64, 36]
channels = [4, 8]
blocks = 1
[train]
steps = 3
batch_size = 4
crop = [32, 24]
warmup_steps = 1
seed = {seed}
"""


@pytest.fixture(scope="module")
def data(tmp_path_factory):
    pytest.importorskip("mitsuba")
    pytest.importorskip("libsumo")
    from simdata.generate import GenerateJob, generate

    out = tmp_path_factory.mktemp("seg") / "data"
    generate(GenerateJob(scene=str(SCENE), out=out, split="train", frames=2, segments=1, seed=3, render=True),
             progress=False)
    generate(GenerateJob(scene=str(SCENE), out=out, split="val", frames=1, segments=1, seed=4, render=True),
             progress=False)
    return out


def _train(tmp: Path, data: Path, name: str, seed: int = 0) -> Path:
    cfg = tmp / f"{name}.toml"
    cfg.write_text(TINY.format(seed=seed))
    assert main(["segmenter", "train", "--data", str(data), "--out", str(tmp / name), "--config", str(cfg)]) == 0
    return tmp / name / "last.pt"


def _one_line(capsys, argv, *needles):
    try:
        rc = main(argv)
    except SystemExit as e:  # usage errors leave through argparse
        rc = e.code
    assert rc == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "Traceback" not in err, err
    for n in needles:
        assert n in err, err
    return err


def test_train_eval_and_learned_prior(data, tmp_path, capsys):
    ckpt = _train(tmp_path, data, "a")
    again = _train(tmp_path, data, "b")
    other = _train(tmp_path, data, "c", seed=1)
    assert ckpt.read_bytes() == again.read_bytes()  # same seed -> same bytes
    assert ckpt.read_bytes() != other.read_bytes()
    state = torch.load(ckpt, map_location="cpu", weights_only=True)
    assert state["kind"] == "hgeo-segmenter" and state["step"] == 3

    capsys.readouterr()
    assert main(["segmenter", "eval", "--ckpt", str(ckpt), "--data", str(data), "--split", "val"]) == 0
    assert "road_boundary" in capsys.readouterr().out
    import json
    res = json.loads((ckpt.parent / "seg_eval.json").read_text())
    assert res["images"] == 6 and all(v is None or 0 <= v <= 1 for v in res["iou"].values())
    import cv2
    png = cv2.imread(str(ckpt.parent / "seg_eval.png"))
    assert png.shape[1] == 3 * 64  # image | prediction | label

    from hgeo.data import DataConfig, OpenLaneDataset, PriorConfig
    from hgeo.data.dataset import prior_cache_key, prior_cache_path

    assert main(["prior", str(data), "--split", "val", "--source", "learned", "--segmenter", str(ckpt),
                 "--out", str(tmp_path / "report")]) == 0
    cfg = DataConfig(prior=PriorConfig(source="learned", segmenter=str(ckpt)))
    ds = OpenLaneDataset(data, "val", cfg, with_images=False)
    cached = prior_cache_path(data, *ds.tokens[0])
    with np.load(cached) as z:
        assert str(z["key"]) == prior_cache_key(cfg)
        stored = z["prior_cams"].astype(np.float32)
    computed = ds.compute_prior_cams(0).numpy()
    assert stored.shape == (6, 4, 200, 100) and np.allclose(stored, computed, atol=1e-2)
    assert np.allclose(ds.prior_views(0).numpy(), stored)
    # the key follows the checkpoint: another segmenter's priors are not taken from this cache
    other_cfg = DataConfig(prior=PriorConfig(source="learned", segmenter=str(other)))
    assert prior_cache_key(other_cfg) != prior_cache_key(cfg)
    # a frame with no prior cached is computed on the fly (no semantic/ is read)
    cached.unlink()
    assert np.allclose(OpenLaneDataset(data, "val", cfg, with_images=False).prior_views(0).numpy(), computed)


def test_error_paths_are_one_line(data, tmp_path, capsys):
    _one_line(capsys, ["segmenter", "train", "--data", str(tmp_path / "nowhere"), "--out", str(tmp_path / "o")],
              "hgeo segmenter train:", "no such directory")
    assert not (tmp_path / "o").exists()
    bad = tmp_path / "bad.toml"
    bad.write_text("[train]\nsteps = 0\n")
    _one_line(capsys, ["segmenter", "train", "--data", str(data), "--out", str(tmp_path / "o"), "--config", str(bad)],
              "bad.toml", "train.steps")
    _one_line(capsys, ["segmenter", "train", "--data", str(data), "--out", str(tmp_path / "o"), "--steps", "0"],
              "--steps")
    junk = tmp_path / "junk.pt"
    junk.write_bytes(b"not a checkpoint")
    _one_line(capsys, ["segmenter", "eval", "--ckpt", str(junk), "--data", str(data)], "junk.pt")
    foreign = tmp_path / "foreign.pt"
    torch.save({"model": {}, "config": {}, "step": 1}, foreign)
    _one_line(capsys, ["segmenter", "eval", "--ckpt", str(foreign), "--data", str(data)], "not a segmenter checkpoint")
    _one_line(capsys, ["segmenter", "eval", "--ckpt", str(foreign), "--data", str(data), "--split", "test"],
              "--split test")
    _one_line(capsys, ["prior", str(data), "--source", "learned"], "prior.segmenter")
    _one_line(capsys, ["prior", str(data), "--source", "learned", "--segmenter", str(tmp_path / "none.pt")],
              "no segmenter checkpoint", "none.pt")


def test_thin_class_levers_train_and_are_stored_only_when_set(data, tmp_path):
    from hgeo.segmenter.checkpoint import load
    from hgeo.segmenter.train import train

    base = SegmenterConfig.from_dict(tomllib.loads(TINY.format(seed=0)))
    levers = base.replace_train(dice_weight=0.5, lovasz_weight=0.5, rare_fraction=0.5,
                                rare_classes=("stop_line", "ped_crossing"), steps=2)
    out = train(levers, data, tmp_path / "levers", log=lambda *_: None)
    assert np.isfinite(out["final_loss"])
    assert 0 < out["cpu_seconds"]
    logged = json.loads((tmp_path / "levers" / "log.jsonl").read_text().splitlines()[0])
    assert {"ce", "dice", "lovasz"} <= set(logged) and 0 <= logged["dice"] <= 1 and 0 <= logged["lovasz"] <= 1
    _, cfg, state = load(tmp_path / "levers" / "last.pt")
    assert cfg.train == levers.train and state["config"]["train.rare_fraction"] == 0.5
    train(base.replace_train(steps=1), data, tmp_path / "plain", log=lambda *_: None)
    _, cfg, state = load(tmp_path / "plain" / "last.pt")
    assert "train.dice_weight" not in state["config"] and cfg.train.dice_weight == 0.0  # left out at defaults


def test_class_weights_favour_thin_classes():
    cfg = SegmenterConfig()
    freq = np.array([0.01, 0.005, 0.01, 0.0, 0.3, 0.675])
    w = class_weights(freq, cfg)
    assert w[SEG_CLASSES.index("divider")] > 5 * w[SEG_CLASSES.index("road")] > 0
    assert w.max() == cfg.train.max_class_weight  # absent stop_line capped
    fixed = cfg.replace_train(class_weights=(1.0,) * 6)
    assert class_weights(freq, fixed).tolist() == [1.0] * 6


def test_learned_against_oracle_scores_both_priors_on_the_same_frames(data, tmp_path):
    from hgeo.prior_score import learned_against_oracle

    ckpt = _train(tmp_path, data, "bev")
    res = learned_against_oracle(data, ckpt, ["val"])
    oracle, learned = res["oracle"], res["learned"]
    assert (oracle["source"], learned["source"]) == ("gt", "learned")
    assert oracle["scored_frames"] == learned["scored_frames"] == 1
    assert set(res["ratio"]) == set(oracle["classes"])
    for c in oracle["classes"]:
        if oracle["iou"][c]:
            assert res["ratio"][c] == pytest.approx(learned["iou"][c] / oracle["iou"][c])
        else:
            assert res["ratio"][c] is None
    assert oracle["iou"]["road_boundary"] > 0.3  # the oracle is the rendered labels, warped
    assert res["oracle_ms_per_frame"] > 0 and res["learned_ms_per_frame"] > 0
    again = learned_against_oracle(data, ckpt, ["val"], oracle=oracle)
    assert again["oracle_ms_per_frame"] is None
    assert again["learned"]["iou"] == learned["iou"] and again["ratio"] == res["ratio"]

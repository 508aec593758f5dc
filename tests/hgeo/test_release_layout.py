"""hgeo on the official release layout: a rendered synthetic dataset of each subset (real SUMO +
Mitsuba, 128x72 for subset_B, the seven Argoverse 2 ring cameras for subset_A) is stripped to exactly
the files the release has (`release_layout.release_copy`: info/*.json, images, data_dict_*; no
manifest.json, semantic/, depth/ or bev/). On that copy `hgeo prior --source learned`,
`hgeo train --steps 5` and `hgeo eval` run, the gt prior fails in one line naming what is missing,
a run pretrained on the synthetic data fine-tunes with `--init-from`, and the official devkit reads
the copy (skipped where `.venv-devkit` is missing)."""

from __future__ import annotations

import json
import pickle
import subprocess
import sys
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
import torch

sys.path.insert(0, str(Path(__file__).parent))
from release_layout import files_of, is_release_file, release_copy

from hgeo.cli import main

ROOT = Path(__file__).resolve().parents[2]
SCENE = ROOT / "configs" / "overfit_scene.toml"  # 128x72, 1 spp
DEVKIT_PYTHON = ROOT / ".venv-devkit" / "bin" / "python"
FRONT = {"subset_B": "CAM_FRONT", "subset_A": "ring_front_center"}
COUNT = {"subset_B": 6, "subset_A": 7}

SEGMENTER = ROOT / "configs" / "experiments" / "segmenter_smoke.toml"  # trains in seconds

#: a model small enough for a few CPU steps; {prior} and {extra} are filled per run
RUN = """
[data]
image_size = [64, 36]
max_lanes = 40
max_te = 8
{cameras}
[data.prior]
{prior}
[model]
embed_dim = 32
num_heads = 2
ffn_dim = 64
backbone_channels = [8, 16, 32, 32]
bev_h = 10
bev_w = 6
bev_layers = 1
pillar_heights = [0.0, 1.0]
sca_points = 1
decoder_layers = 2
num_queries = 8
num_te_queries = {te_queries}
te_layers = 1
[model.gcl]
proj_dim = 16
[train]
steps = 5
batch_size = 2
warmup_steps = 1
log_interval = 1
"""


def run_config(path: Path, prior: str, cameras: tuple[str, ...] = (), te_queries: int = 4) -> Path:
    listed = f"cameras = {json.dumps(list(cameras))}" if cameras else ""
    path.write_text(RUN.format(prior=prior, cameras=listed, te_queries=te_queries))
    return path


@pytest.fixture(scope="module", params=["subset_B", "subset_A"])
def release(request, tmp_path_factory):
    """(subset, synthetic dataset, its release-shaped copy, a segmenter trained on the synthetic labels)."""
    pytest.importorskip("mitsuba")
    pytest.importorskip("libsumo")
    from simdata.generate import GenerateJob, generate

    subset = request.param
    base = tmp_path_factory.mktemp(subset)
    syn = base / "synthetic"
    for split, frames, seed in (("train", 2, 3), ("val", 1, 4)):
        generate(GenerateJob(scene=str(SCENE), out=syn, split=split, frames=frames, segments=1, seed=seed,
                             render=True, subset=subset), progress=False)
    assert main(["segmenter", "train", "--data", str(syn), "--out", str(base / "seg"), "--config", str(SEGMENTER)]) == 0
    rel = release_copy(syn, base / "release", subset)
    return SimpleNamespace(subset=subset, syn=syn, rel=rel, seg=base / "seg" / "last.pt", base=base)


def _frame_jsons(root: Path) -> list[Path]:
    return sorted(p for p in root.glob("*/*/info/*.json") if not p.name.endswith("-ls.json"))


def _one_line_failure(capsys, argv, *needles) -> str:
    capsys.readouterr()
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "Traceback" not in err, err
    for n in needles:
        assert n in err, err
    return err


def test_the_copy_holds_only_what_the_release_has(release):
    from hgeo.dataformat import frame_cameras, read_index

    files = files_of(release.rel)
    assert files and all(is_release_file(f, release.subset) for f in files)
    assert not any(Path(f).parts[-1] == "manifest.json" or {"semantic", "depth", "bev", "sumo"} & set(Path(f).parts)
                   for f in files)
    assert any(f.endswith("-ls.json") for f in files) == (release.subset == "subset_A")  # the Map Element Bucket
    index = read_index(release.rel)
    assert index.subset == release.subset and sorted(index.splits) == ["train", "val"]
    for path in _frame_jsons(release.rel):
        meta = json.loads(path.read_text())
        cams = frame_cameras(meta, path)
        assert cams[0] == FRONT[release.subset] and len(cams) == COUNT[release.subset]
        assert all((release.rel / meta["sensor"][c]["image_path"]).is_file() for c in cams)


def test_prior_train_eval_on_the_release_copy(release, tmp_path, capsys):
    rel, n = release.rel, COUNT[release.subset]
    # the oracle priors need what only a rendered dataset has; the message names it
    _one_line_failure(capsys, ["prior", str(rel), "--source", "gt"], "semantic/", "manifest.json", "--source learned")
    # the learned prior: from the camera images and the frame JSON only
    capsys.readouterr()
    assert main(["prior", str(rel), "--source", "learned", "--segmenter", str(release.seg),
                 "--out", str(tmp_path / "report")]) == 0
    from hgeo.data import DataConfig, OpenLaneDataset, PriorConfig
    from hgeo.data.dataset import prior_cache_key, prior_cache_path

    cfg = DataConfig(prior=PriorConfig(source="learned", segmenter=str(release.seg)))
    ds = OpenLaneDataset(rel, "val", cfg, with_images=False)
    assert ds.subset == release.subset and len(ds.cameras) == n
    with np.load(prior_cache_path(rel, *ds.tokens[0])) as z:
        assert str(z["key"]) == prior_cache_key(cfg) and z["prior_cams"].shape == (n, 4, 200, 100)
    report = json.loads((tmp_path / "report" / "prior_iou.json").read_text())
    assert report["frames"] == 3 and report["subset"] == release.subset
    # scored against the lane-segment frames where the release has them (subset_A), else only cached
    assert report["scored_frames"] == (3 if release.subset == "subset_A" else 0)

    prior = f'source = "learned"\nsegmenter = "{release.seg}"'
    run = tmp_path / "run"
    assert main(["train", "--config", str(run_config(tmp_path / "run.toml", prior)), "--data", str(rel),
                 "--out", str(run), "--steps", "5", "--no-progress"]) == 0
    stored = json.loads((run / "config.json").read_text())["config"]
    assert stored["data.cameras"][0] == FRONT[release.subset] and len(stored["data.cameras"]) == n
    assert stored["model.num_cams"] == n
    state = torch.load(run / "last.pt", map_location="cpu", weights_only=True)
    assert state["step"] == 5 and tuple(state["model"]["bev_encoder.cam_embed"].shape) == (n, 32)

    capsys.readouterr()
    assert main(["eval", "--ckpt", str(run / "last.pt"), "--data", str(rel), "--out", str(tmp_path / "m.json")]) == 0
    metrics = json.loads((tmp_path / "m.json").read_text())
    assert metrics["frames"] == 1 and metrics["split"] == "val" and 0.0 <= metrics["OLS"] <= 1.0
    _one_line_failure(capsys, ["eval", "--ckpt", str(run / "last.pt"), "--data", str(rel), "--drop-cams", "CAM_TOP"],
                      "CAM_TOP", FRONT[release.subset])


def test_pretrain_on_synthetic_then_fine_tune_on_the_release_copy(release, tmp_path, capsys):
    """The README's recipe with a small model: the learned prior's segmenter trained on the synthetic
    labels, pretraining on the synthetic data (here on six cameras and four traffic-element queries),
    fine-tuning on the release with --init-from (all cameras, six queries)."""
    from hgeo.train.checkpoint import init_from, load_checkpoint
    from hgeo.train.config import Config
    from hgeo.train.factory import build_model

    cams = tuple(json.loads(_frame_jsons(release.syn)[0].read_text())["sensor"])
    pre, fine = tmp_path / "pretrain", tmp_path / "finetune"
    learned = f'source = "learned"\nsegmenter = "{release.seg}"'
    pre_cfg = run_config(tmp_path / "pre.toml", learned, cameras=cams[:6], te_queries=4)
    assert main(["prior", str(release.syn), "--source", "learned", "--segmenter", str(release.seg)]) == 0
    assert main(["train", "--config", str(pre_cfg), "--data", str(release.syn), "--out", str(pre), "--steps", "5",
                 "--no-progress"]) == 0
    fine_cfg = run_config(tmp_path / "fine.toml", learned, te_queries=6)
    capsys.readouterr()
    assert main(["train", "--config", str(fine_cfg), "--data", str(release.rel), "--out", str(fine), "--steps", "5",
                 "--no-progress", "--init-from", str(pre / "last.pt")]) == 0
    out = capsys.readouterr().out
    assert f"--init-from {pre / 'last.pt'}: loaded" in out and "te_head.query" in out
    assert ("bev_encoder.cam_embed [6, 32] -> [7, 32]" in out) == (release.subset == "subset_A")

    # what was loaded is the pretrained tensor, what was skipped differs in shape only
    cfg = Config.from_flat(json.loads((fine / "config.json").read_text())["config"])
    model, _, _ = build_model(cfg.model)
    report = init_from(model, pre / "last.pt")
    weights = load_checkpoint(pre / "last.pt")["model"]
    own = model.state_dict()
    assert report.loaded and not report.missing and not report.unexpected
    assert all(torch.equal(own[k], weights[k]) for k in report.loaded)
    skipped = {name for name, _, _ in report.mismatched}
    assert all(tuple(weights[k].shape) != tuple(own[k].shape) for k in skipped)
    assert any(k.startswith("te_head.") for k in skipped)
    assert ("bev_encoder.cam_embed" in skipped) == (release.subset == "subset_A")

    assert main(["eval", "--ckpt", str(fine / "last.pt"), "--data", str(release.rel)]) == 0
    _one_line_failure(capsys, ["train", "--config", str(fine_cfg), "--data", str(release.rel), "--out", str(fine),
                               "--resume", "--init-from", str(pre / "last.pt")], "--init-from", "--resume")
    _one_line_failure(capsys, ["train", "--config", str(fine_cfg), "--data", str(release.rel),
                               "--out", str(tmp_path / "other"), "--init-from", str(tmp_path / "none.pt")],
                      "--init-from", "none.pt")
    assert not (tmp_path / "other").exists()


DEVKIT_READ = """
import json, sys
from openlanev2.centerline.preprocessing import collect as collect_cl
from openlanev2.centerline.dataset import Collection
root, subset = sys.argv[1], sys.argv[2]
data_dict = json.load(open(f'{root}/data_dict_{subset}.json'))
collect_cl(root, {'val': data_dict['val']}, 'devkit_val', point_interval=20)
if subset == 'subset_A':
    from openlanev2.lanesegment.preprocessing import collect as collect_ls
    collect_ls(root, data_dict, 'devkit_ls', with_sd_map=True,
               n_points={'centerline': 10, 'left_laneline': 10, 'right_laneline': 10, 'area': 20})
collection = Collection(root, root, 'devkit_val')
out = {}
for key in collection.keys:
    frame = collection.get_frame_via_identifier(key)
    out['/'.join(key)] = {c: list(frame.get_rgb_image(c).shape) for c in frame.get_camera_list()}
json.dump(out, open(root + '/devkit_read.json', 'w'))
"""


@pytest.mark.skipif(not DEVKIT_PYTHON.exists(), reason=f"official devkit interpreter {DEVKIT_PYTHON} not found")
def test_the_devkit_reads_the_release_copy(release, tmp_path):
    import shutil

    import cv2

    from hgeo.dataformat import frame_cameras

    root = tmp_path / "rel"
    shutil.copytree(release.rel, root, ignore=shutil.ignore_patterns("prior", "prior_report"))
    subprocess.run([str(DEVKIT_PYTHON), "-c", DEVKIT_READ, str(root), release.subset], check=True,
                   capture_output=True, cwd=tmp_path)
    with open(root / f"data_dict_{release.subset}_val.pkl", "rb") as f:
        ours = pickle.load(f)
    with open(root / "devkit_val.pkl", "rb") as f:
        theirs = pickle.load(f)
    assert list(ours) == list(theirs)  # the stripped copy's collection is the one the devkit makes from it
    for key, frame in theirs.items():
        lanes = [lane["points"] for lane in frame["annotation"]["lane_centerline"]]
        assert all(np.array_equal(a["points"], b) for a, b in zip(ours[key]["annotation"]["lane_centerline"], lanes))
    read = json.loads((root / "devkit_read.json").read_text())
    assert len(read) == 1
    for key, shapes in read.items():
        split, seg, ts = key.split("/")
        meta = json.loads((root / split / seg / "info" / f"{ts}.json").read_text())
        assert sorted(shapes) == sorted(frame_cameras(meta))
        for cam, shape in shapes.items():
            assert list(cv2.imread(str(root / meta["sensor"][cam]["image_path"])).shape) == shape
    if release.subset == "subset_A":  # the lane-segment frames and the SD map, as the release ships them
        with open(root / "devkit_ls.pkl", "rb") as f:
            ls = pickle.load(f)
        assert len(ls) == 3 and all("sd_map" in frame["sensor"] for frame in ls.values())


def test_a_listed_camera_the_frame_lacks_is_named(release):
    from hgeo.data import DataConfig, OpenLaneDataset, PriorConfig
    from hgeo.dataformat import DatasetError

    cfg = DataConfig(cameras=(FRONT[release.subset], "CAM_TOP"), prior=PriorConfig(source="none"))
    ds = OpenLaneDataset(release.rel, "val", cfg)
    with pytest.raises(DatasetError, match=r"info/\d+\.json: key sensor\.CAM_TOP missing"):
        ds[0]


def _index_files(root: Path, names: dict) -> Path:
    root.mkdir()
    for name, content in names.items():
        if name.endswith(".pkl"):
            (root / name).write_bytes(pickle.dumps(content))
        else:
            (root / name).write_text(json.dumps(content))
    return root


def test_the_index_and_subset_come_from_the_files_present(tmp_path):
    from hgeo.dataformat import DatasetError, read_index

    one = {"val": {"10000": ["315970.json"]}}
    both = _index_files(tmp_path / "both", {"data_dict_subset_A.json": {"train": {"00000": ["1.json"]}},
                                            "data_dict_subset_B.json": one, "data_dict_sample.json": one})
    with pytest.raises(DatasetError, match="subset_A, subset_B: pick one with data.subset"):
        read_index(both)
    assert read_index(both, "subset_B").splits == one
    assert read_index(both, "subset_A").path.name == "data_dict_subset_A.json"
    with pytest.raises(DatasetError, match="no data_dict_subset_C.json"):
        read_index(both, "subset_C")
    # the collections alone (the devkit's preprocess output): the index is rebuilt from their keys
    pkl = _index_files(tmp_path / "pkl", {
        "data_dict_subset_A_train.pkl": {("train", "00000", "1"): {}, ("train", "00000", "2"): {}},
        "data_dict_subset_A_val.pkl": {("val", "00001", "3"): {}},
        "data_dict_subset_A_val_ls.pkl": {("val", "00001", "3"): {}}})
    index = read_index(pkl)
    assert index.subset == "subset_A"
    assert index.splits == {"train": {"00000": ["1.json", "2.json"]}, "val": {"00001": ["3.json"]}}
    bad = _index_files(tmp_path / "bad", {"data_dict_subset_B.json": {"val": {"../x": ["1.json"]}}})
    with pytest.raises(ValueError, match="segment id"):
        read_index(bad)
    with pytest.raises(DatasetError, match="no such dataset directory"):
        read_index(tmp_path / "nowhere")


def test_cameras_front_first_and_the_camera_count_config():
    from hgeo.config import ConfigError
    from hgeo.dataformat import frame_cameras
    from hgeo.train.config import Config

    sensor = {c: {} for c in ("ring_side_left", "ring_front_center", "ring_rear_left")}
    assert frame_cameras({"sensor": sensor}) == ("ring_front_center", "ring_side_left", "ring_rear_left")
    assert frame_cameras({"sensor": {"b": {}, "a": {}}}) == ("b", "a")  # no known front camera: the table's order
    with pytest.raises(ValueError, match="camera name"):
        frame_cameras({"sensor": {"../up": {}}}, "f.json")
    with pytest.raises(ValueError, match="f.json: key 'sensor'"):
        frame_cameras({}, "f.json")
    seven = [f"c{i}" for i in range(7)]
    cfg = Config.from_dict({"data": {"cameras": seven}})
    assert cfg.model.num_cams == 7 and cfg.model.views == 7
    assert Config.from_dict({}).model.views == 6
    with pytest.raises(ConfigError, match="model.num_cams = 6 disagrees with data.cameras"):
        Config.from_dict({"data": {"cameras": seven}, "model": {"num_cams": 6}})
    with pytest.raises(ConfigError, match="data.cameras must be distinct"):
        Config.from_dict({"data": {"cameras": ["a", "a"]}})


def test_a_seven_camera_model_and_init_from_a_six_camera_one(tmp_path):
    from hgeo.models import TopoModel
    from hgeo.models.config import tiny_config
    from hgeo.train.checkpoint import init_from

    six, seven = TopoModel(tiny_config(num_cams=6)), TopoModel(tiny_config(num_cams=7, num_te_queries=5))
    assert tuple(seven.bev_encoder.cam_embed.shape) == (7, tiny_config().embed_dim)
    feats = torch.zeros(1, 8, tiny_config().embed_dim, 2, 2)
    with pytest.raises(ValueError, match="8 camera views, the model takes 7"):
        seven.bev_encoder(feats, None, None, None)
    torch.save({"model": six.state_dict(), "config": {}, "step": 0}, tmp_path / "six.pt")
    report = init_from(seven, tmp_path / "six.pt")
    mismatched = {n: (a, b) for n, a, b in report.mismatched}
    assert mismatched["bev_encoder.cam_embed"] == ((6, 32), (7, 32))
    assert {"te_head.query", "te_head.query_pos"} <= set(mismatched)
    assert all(torch.equal(seven.state_dict()[k], six.state_dict()[k]) for k in report.loaded)
    assert len(report.loaded) + len(report.mismatched) == len(seven.state_dict())
    assert any("skipped (shape): " in line and "bev_encoder.cam_embed [6, 32] -> [7, 32]" in line
               for line in report.lines())
    (tmp_path / "junk.pt").write_bytes(b"not a checkpoint")
    with pytest.raises(ValueError, match="junk.pt"):
        init_from(seven, tmp_path / "junk.pt")
    torch.save({"weights": [1, 2]}, tmp_path / "other.pt")
    with pytest.raises(ValueError, match='other.pt has no model state dict'):
        init_from(seven, tmp_path / "other.pt")


def test_two_subsets_side_by_side(release, tmp_path, capsys):
    """The release keeps both subsets' indexes in one folder: commands ask for one, a run keeps its own."""
    import shutil

    root = tmp_path / "both"
    shutil.copytree(release.rel, root, ignore=shutil.ignore_patterns("prior", "prior_report"))
    other = {"subset_A": "subset_B", "subset_B": "subset_A"}[release.subset]
    index = json.loads((root / f"data_dict_{release.subset}.json").read_text())
    (root / f"data_dict_{other}.json").write_text(json.dumps({"val": index["val"]}))
    _one_line_failure(capsys, ["prior", str(root), "--source", "learned", "--segmenter", str(release.seg)],
                      "subset_A, subset_B", "--subset")
    assert main(["prior", str(root), "--subset", release.subset, "--source", "learned", "--segmenter",
                 str(release.seg), "--no-cache"]) == 0
    cfg = run_config(tmp_path / "run.toml", f'source = "learned"\nsegmenter = "{release.seg}"')
    cfg.write_text(cfg.read_text().replace("[data]\n", f'[data]\nsubset = "{release.subset}"\n', 1))
    assert main(["train", "--config", str(cfg), "--data", str(root), "--out", str(tmp_path / "run"), "--steps", "2",
                 "--no-progress"]) == 0
    capsys.readouterr()  # eval takes the run's subset, and scores against that subset's collection
    assert main(["eval", "--ckpt", str(tmp_path / "run" / "last.pt"), "--data", str(root)]) == 0
    assert "(1 frames, step 2)" in capsys.readouterr().out


def test_the_oracle_prior_of_each_rig_on_the_synthetic_data(release):
    """Where the labels exist (the synthetic set), the gt prior lands on the BEV raster in both rigs:
    subset_A's portrait front camera is warped beside the landscape ones."""
    from hgeo.data import DataConfig, PriorConfig
    from hgeo.prior_score import compute

    res = compute(release.syn, DataConfig(prior=PriorConfig(source="gt")), write_cache=False, log=lambda *_: None)
    assert res["frames"] == res["scored_frames"] == 3 and res["subset"] == release.subset
    assert res["iou"]["divider"] > 0.3 and res["iou"]["road_boundary"] > 0.3  # ~0.55 for both rigs at 128 px

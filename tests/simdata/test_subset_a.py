"""`simdata generate --subset subset_A`: the seven Argoverse 2 ring cameras rendered (the front one
portrait), subset_A's file names, `simdata validate` / `preview` on it, and the official devkit
collecting and reading it (skipped where `.venv-devkit` is missing)."""

import json
import pickle
import subprocess
from pathlib import Path

import cv2
import numpy as np
import pytest

from simdata.generate import GenerateJob, generate
from simdata.preview import contact_sheet, preview
from simdata.sdmap import ego_sdmap, read_sdmap
from simdata.validate import validate

from .conftest import rendered_tiny_preset

ROOT = Path(__file__).resolve().parents[2]
DEVKIT_PYTHON = ROOT / ".venv-devkit" / "bin" / "python"
AV2_ORDER = ["ring_front_center", "ring_front_left", "ring_front_right", "ring_rear_left", "ring_rear_right",
             "ring_side_left", "ring_side_right"]
#: 96 x 54 is 0.06 of nuScenes' 1600 x 900: the Argoverse 2 cameras at 123 x 93, the front one 93 x 123
RENDER = "[rig]\nimage_size = [96, 54]\n[render]\nenabled = true\nspp = 1\nmax_depth = 1\n"


@pytest.fixture(scope="module")
def dataset(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("subset_a")
    rendered_tiny_preset(root / "p.toml", RENDER)
    generate(GenerateJob(scene=str(root / "p.toml"), out=root / "ds", split="val", frames=2, segments=1, seed=3,
                         subset="subset_A"), progress=False)
    return root / "ds"


def _first_frame(root: Path) -> tuple[Path, dict]:
    data_dict = json.loads((root / "data_dict_subset_A.json").read_text())
    seg, frames = next(iter(data_dict["val"].items()))
    path = root / "val" / seg / "info" / frames[0]
    return path, json.loads(path.read_text())


def test_subset_a_files_cameras_and_images(dataset):
    names = sorted(p.name for p in dataset.iterdir() if p.name.startswith("data_dict"))
    assert names == ["data_dict_subset_A.json", "data_dict_subset_A_val.pkl", "data_dict_subset_A_val_lanesegnet.pkl"]
    path, meta = _first_frame(dataset)
    assert list(meta["sensor"]) == AV2_ORDER
    for cam, block in meta["sensor"].items():
        K = np.asarray(block["intrinsic"]["K"])
        img = cv2.imread(str(dataset / block["image_path"]))
        assert img.shape[:2] == (round(2 * K[1, 2]), round(2 * K[0, 2])), cam  # the size K says
        assert img.shape[:2] == ((123, 93) if cam == "ring_front_center" else (93, 123)), cam
        sem = cv2.imread(str(path.parents[1] / "semantic" / cam / f"{meta['timestamp']}.png"), cv2.IMREAD_UNCHANGED)
        assert sem.shape == img.shape[:2] and len(np.unique(sem)) > 2, cam  # rendered scene content
    segment = json.loads((path.parents[1] / "segment.json").read_text())
    assert segment["rig"] == "av2"
    with open(dataset / "data_dict_subset_A_val.pkl", "rb") as f:
        collected = pickle.load(f)
    assert list(next(iter(collected.values()))["sensor"]) == AV2_ORDER
    assert validate(dataset).ok, validate(dataset).problems


def test_subset_a_portrait_front_camera_sees_the_road_ahead(dataset):
    """The lane the ego drives in projects, through the written calibration, onto road pixels of
    the portrait front camera's label image, below the horizon and around the centre column."""
    path, meta = _first_frame(dataset)
    cam = meta["sensor"]["ring_front_center"]
    R, t = np.asarray(cam["extrinsic"]["rotation"]), np.asarray(cam["extrinsic"]["translation"])
    K = np.asarray(cam["intrinsic"]["K"])
    p_cam = (np.array([[12.0, 0.0, 0.0], [20.0, 0.0, 0.0]]) - t) @ R  # on the ground ahead of the ego
    uv = (p_cam @ K.T)[:, :2] / p_cam[:, 2:]
    sem = cv2.imread(str(path.parents[1] / "semantic" / "ring_front_center" / f"{meta['timestamp']}.png"),
                     cv2.IMREAD_UNCHANGED)
    from simdata.semantics import ROAD_SURFACE_CLASSES, SemanticClass

    ground = {int(c) for c in ROAD_SURFACE_CLASSES} | {int(SemanticClass.VEHICLE)}  # or a car ahead on it
    for u, v in uv:
        assert 0.35 * sem.shape[1] < u < 0.65 * sem.shape[1] and sem.shape[0] / 2 < v < sem.shape[0]
        assert int(sem[int(v), int(u)]) in ground


def test_subset_a_preview_and_sheet(dataset, tmp_path):
    preview(dataset, tmp_path / "p.png")
    assert cv2.imread(str(tmp_path / "p.png")) is not None
    sheet = cv2.imread(str(contact_sheet(dataset, tmp_path / "s.png")))
    # two rows of RGB and two of labels, each as tall as a landscape camera; four tiles wide at most
    assert sheet.shape[0] == 4 * 93 and sheet.shape[1] > 4 * 123
    assert sheet[: 93, 123:246].std() > 5  # the letterboxed portrait front camera has content


DEVKIT_READ = """
import json, pickle, sys
from openlanev2.centerline.preprocessing import collect as collect_cl
from openlanev2.lanesegment.preprocessing import collect as collect_ls
from openlanev2.centerline.dataset import Collection
root = sys.argv[1]
data_dict = json.load(open(root + '/data_dict_subset_A.json'))
collect_cl(root, data_dict, 'devkit_val', point_interval=20)
collect_ls(root, data_dict, 'devkit_val_ls',
           n_points={'centerline': 10, 'left_laneline': 10, 'right_laneline': 10, 'area': 20})
collect_cl(root, data_dict, 'devkit_val_sd', point_interval=20, with_sd_map=True)
collection = Collection(root, root, 'devkit_val_sd')
out = {}
for key in collection.keys:
    frame = collection.get_frame_via_identifier(key)
    cams = [c for c in frame.get_camera_list() if c != 'sd_map']
    out['/'.join(key)] = {
        'cameras': cams,
        'image_shapes': [list(frame.get_rgb_image(c).shape) for c in cams],
        'sd_map': {k: [v.tolist() for v in lines] for k, lines in frame.get_sd_map().items()},
    }
json.dump(out, open(root + '/devkit_read.json', 'w'))
"""


@pytest.mark.skipif(not DEVKIT_PYTHON.exists(), reason=f"official devkit interpreter {DEVKIT_PYTHON} not found")
def test_devkit_collects_and_reads_subset_a(dataset, tmp_path):
    import shutil

    root = tmp_path / "ds"
    shutil.copytree(dataset, root)
    subprocess.run([str(DEVKIT_PYTHON), "-c", DEVKIT_READ, str(root)], check=True, capture_output=True, cwd=tmp_path)
    from .test_devkit_collect import _assert_same

    for ours_name, theirs_name, resampled in (("data_dict_subset_A_val.pkl", "devkit_val.pkl", False),
                                              ("data_dict_subset_A_val_lanesegnet.pkl", "devkit_val_ls.pkl", True)):
        with open(root / ours_name, "rb") as f:
            ours = pickle.load(f)
        with open(root / theirs_name, "rb") as f:
            theirs = pickle.load(f)
        assert list(ours) == list(theirs)
        _assert_same(ours, theirs, ours_name, resampled)
    read = json.loads((root / "devkit_read.json").read_text())
    assert len(read) == 2
    for token, frame in read.items():
        split, seg, ts = token.split("/")
        meta = json.loads((root / split / seg / "info" / f"{ts}.json").read_text())
        assert frame["cameras"] == AV2_ORDER
        assert frame["image_shapes"][0] == [123, 93, 3] and frame["image_shapes"][1] == [93, 123, 3]
        pose = np.eye(4)
        pose[:3, :3], pose[:3, 3] = meta["pose"]["rotation"], meta["pose"]["translation"]
        ours = ego_sdmap(read_sdmap(root / split / seg / "sdmap.json"), pose)
        assert sum(len(v) for v in ours.values()) > 0
        for category, lines in ours.items():
            assert len(frame["sd_map"][category]) == len(lines), category
            for a, b in zip(lines, frame["sd_map"][category]):
                np.testing.assert_allclose(a, np.asarray(b), atol=1e-3)  # the devkit keeps float32


def test_a_preset_naming_the_av2_rig_writes_subset_a(tmp_path):
    """`[rig] cameras = "av2"` makes subset_A the default of `simdata generate`; --subset subset_B
    still picks the nuScenes rig for the same preset."""
    from simdata.cli import main

    rendered_tiny_preset(tmp_path / "p.toml", '[rig]\ncameras = "av2"\n[render]\nenabled = false\n')
    args = ["generate", str(tmp_path / "p.toml"), "--frames", "1", "--quiet"]
    assert main([*args, "--out", str(tmp_path / "a")]) == 0
    assert main([*args, "--out", str(tmp_path / "b"), "--subset", "subset_B"]) == 0
    _, meta = _first_frame_of(tmp_path / "a", "subset_A", "train")
    assert list(meta["sensor"]) == AV2_ORDER
    _, meta = _first_frame_of(tmp_path / "b", "subset_B", "train")
    assert next(iter(meta["sensor"])) == "CAM_FRONT" and len(meta["sensor"]) == 6
    assert not (tmp_path / "b" / "data_dict_subset_A.json").exists()


def _first_frame_of(root: Path, subset: str, split: str) -> tuple[Path, dict]:
    data_dict = json.loads((root / f"data_dict_{subset}.json").read_text())
    seg, frames = next(iter(data_dict[split].items()))
    path = root / split / seg / "info" / frames[0]
    return path, json.loads(path.read_text())

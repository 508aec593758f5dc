"""End-to-end generation with rendering (real SUMO + real Mitsuba, tiny images)."""

import json

import cv2
import numpy as np
import pytest

from simdata.generate import GenerateJob, generate
from simdata.validate import validate

from .conftest import rendered_tiny_preset

RENDER = "[render]\nenabled = true\nspp = 2\nresolution_scale = 0.1\n"


def _run(root, name, workers, segments=2, frames=2):
    preset = rendered_tiny_preset(root / "tiny_rendered.toml", RENDER)
    out = root / name
    generate(GenerateJob(scene=str(preset), out=out, split="train", frames=frames, segments=segments, seed=2,
                         workers=workers), progress=False)
    return out


@pytest.fixture(scope="module")
def root(tmp_path_factory):
    return tmp_path_factory.mktemp("render")


@pytest.fixture(scope="module")
def rendered(root):
    return _run(root, "a", workers=1)


def test_rendered_layout_and_manifest(rendered):
    manifest = json.loads((rendered / "manifest.json").read_text())
    assert manifest["splits"]["train"]["rendered"] is True
    assert manifest["semantic_classes"]["sky"] == 0 and "road" in manifest["semantic_classes"]
    meta = json.loads(next((rendered / "train" / "00000" / "info").glob("*[0-9].json")).read_text())
    for cam, block in meta["sensor"].items():
        K = np.asarray(block["intrinsic"]["K"])
        rgb = cv2.imread(str(rendered / block["image_path"]))
        assert rgb.shape == (90, 160, 3), cam  # 1600x900 at resolution_scale 0.1, and K says the same
        assert (2 * K[0, 2], 2 * K[1, 2]) == (160, 90)
        sem = cv2.imread(str(rendered / "train" / "00000" / "semantic" / cam / f"{meta['timestamp']}.png"),
                         cv2.IMREAD_UNCHANGED)
        depth = cv2.imread(str(rendered / "train" / "00000" / "depth" / cam / f"{meta['timestamp']}.png"),
                           cv2.IMREAD_UNCHANGED)
        assert sem.dtype == np.uint8 and depth.dtype == np.uint16
        assert set(np.unique(sem)) <= set(manifest["semantic_classes"].values())
        assert np.array_equal(depth == 0, sem == manifest["semantic_classes"]["sky"])


def test_rendered_dataset_validates(rendered):
    assert validate(rendered).problems == []


def test_validate_catches_a_missing_image(rendered, tmp_path):
    import shutil

    root = tmp_path / "copy"
    shutil.copytree(rendered, root)
    victim = next((root / "train" / "00001" / "image" / "CAM_BACK").glob("*.jpg"))
    victim.unlink()
    assert any(str(victim) in p and "missing" in p for p in validate(root).problems)


def test_rendering_is_deterministic_across_worker_counts(rendered, root):
    other = _run(root, "b", workers=2)
    files = sorted(p.relative_to(rendered) for p in rendered.rglob("*") if p.is_file())
    assert files == sorted(p.relative_to(other) for p in other.rglob("*") if p.is_file())
    assert [f for f in files if (rendered / f).read_bytes() != (other / f).read_bytes()] == []


def test_validate_reports_truncated_and_corrupted_images(rendered, tmp_path):
    import shutil

    root = tmp_path / "copy"
    shutil.copytree(rendered, root)
    jpg = next((root / "train" / "00000" / "image" / "CAM_FRONT").glob("*.jpg"))
    jpg.write_bytes(jpg.read_bytes()[: jpg.stat().st_size // 2])
    png = next((root / "train" / "00001" / "semantic" / "CAM_BACK").glob("*.png"))
    png.write_bytes(b"\x89PNG\r\n\x1a\n" + bytes(64) + png.read_bytes()[-12:])
    problems = validate(root).problems
    assert any(p.startswith(f"{jpg}: image is truncated") for p in problems), problems
    assert any(p.startswith(f"{png}: image is corrupted") for p in problems), problems
    assert any(p.startswith(f"{jpg}: checksum mismatch") for p in problems)


def test_stats_has_pixel_fractions_of_rendered_classes(rendered, tmp_path):
    from simdata.stats import dataset_stats, plot_stats

    st = dataset_stats(rendered)
    fractions = st.class_fractions
    assert {"sky", "road"} <= set(fractions) and abs(sum(fractions.values()) - 1.0) < 1e-9
    assert st.frames == {"train": 4} and len(st.lanes_per_frame) == 4
    assert plot_stats(st, tmp_path / "s.png").stat().st_size > 0


def test_rendered_frame_has_bev_raster_palette_and_contact_sheet(rendered, tmp_path):
    from simdata.bev_raster import read_bev
    from simdata.cli import main

    ts = json.loads(next((rendered / "train" / "00000" / "info").glob("*[0-9].json")).read_text())["timestamp"]
    bev = read_bev(rendered / "train" / "00000" / "bev" / f"{ts}.png")
    assert bev.shape[0] == 4 and bev.any()
    assert (rendered / "palette.json").is_file()
    out = tmp_path / "sheet.png"
    assert main(["preview", str(rendered), "--sheet", "--out", str(out)]) == 0
    assert out.read_bytes()[:4] == b"\x89PNG"

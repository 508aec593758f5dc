"""`[rig] calibration_*`: an extrinsic error in the written calibration only (not the render, not the GT)."""

import json
import math

import numpy as np
import pytest

from simdata.config import ConfigError, load_scene
from simdata.generate import GenerateJob, generate
from simdata.rig import Rig

from .conftest import rendered_tiny_preset

RENDER = """[frames]
hz = 2.0
count = 2
[rig]
image_size = [64, 36]
{calibration}
[render]
spp = 1
"""
ERROR = "calibration_yaw_deg = 2.0\ncalibration_pitch_deg = 1.0\ncalibration_lever_arm_m = 0.1\n"


def _generate(tmp_path, name, calibration, render=True):
    scene = rendered_tiny_preset(tmp_path / f"{name}.toml", RENDER.format(calibration=calibration))
    out = tmp_path / name
    generate(GenerateJob(scene=str(scene), out=out, split="val", frames=2, segments=1, seed=3, render=render),
             progress=False)
    return out


def _frames(root):
    return [json.loads(p.read_text()) for p in sorted((root / "val" / "00000" / "info").glob("*[0-9].json"))]


@pytest.fixture(scope="module")
def pair(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("calib_error")
    return _generate(tmp, "true", ""), _generate(tmp, "wrong", ERROR)


def _angle_deg(r_a, r_b) -> float:
    cos = (np.trace(np.asarray(r_a).T @ np.asarray(r_b)) - 1) / 2
    return math.degrees(math.acos(min(1.0, max(-1.0, cos))))


def test_written_calibration_is_off_by_the_error(pair):
    true, wrong = pair
    a, b = math.radians(1.0), math.radians(2.0)  # pitch about camera x, then yaw about camera y
    expected = math.degrees(math.acos((math.cos(a) + math.cos(b) + math.cos(a) * math.cos(b) - 1) / 2))
    for a, b in zip(_frames(true), _frames(wrong), strict=True):
        assert a["pose"] == b["pose"]
        for cam, entry in a["sensor"].items():
            ea, eb = entry["extrinsic"], b["sensor"][cam]["extrinsic"]
            assert _angle_deg(ea["rotation"], eb["rotation"]) == pytest.approx(expected, abs=1e-6)
            dt = np.subtract(eb["translation"], ea["translation"])
            assert np.linalg.norm(dt) == pytest.approx(0.1, abs=1e-9)
            assert dt[2] == pytest.approx(0.0, abs=1e-12)
            assert entry["intrinsic"] == b["sensor"][cam]["intrinsic"]


def test_render_and_ground_truth_keep_the_true_rig(pair):
    true, wrong = pair
    for a, b in zip(_frames(true), _frames(wrong), strict=True):
        assert a["annotation"] == b["annotation"]  # lanes and the traffic-element boxes of the true camera
    images = sorted((true / "val" / "00000" / "image").rglob("*.jpg"))
    assert images
    for path in images:
        assert path.read_bytes() == (wrong / path.relative_to(true)).read_bytes()


def test_same_seed_same_error(tmp_path, pair):
    again = _generate(tmp_path, "again", ERROR, render=False)
    for a, b in zip(_frames(pair[1]), _frames(again), strict=True):
        assert a["sensor"] == b["sensor"]


def test_signs_do_not_depend_on_the_magnitude():
    rig = Rig.nuscenes(64, 36)
    small = rig.miscalibrated(np.random.default_rng(5), yaw_deg=0.5, pitch_deg=0.5, lever_arm_m=0.01)
    large = rig.miscalibrated(np.random.default_rng(5), yaw_deg=2.0, pitch_deg=2.0, lever_arm_m=0.04)
    for c0, c1, c2 in zip(rig.cameras, small.cameras, large.cameras, strict=True):
        d1 = c1.ego_SE3_cam[:3, 3] - c0.ego_SE3_cam[:3, 3]
        d2 = c2.ego_SE3_cam[:3, 3] - c0.ego_SE3_cam[:3, 3]
        assert d2 == pytest.approx(4 * d1)
    assert rig.miscalibrated(np.random.default_rng(5)) is rig


def test_out_of_range_error_is_one_line(tmp_path):
    path = rendered_tiny_preset(tmp_path / "bad.toml", RENDER.format(calibration="calibration_yaw_deg = 30.0"))
    with pytest.raises(ConfigError, match=r"rig\.calibration_yaw_deg: expected a number in \[0\.0, 10\.0\], got 30\.0"):
        load_scene(path)

"""The written files are self-consistent: traffic-element boxes and centerlines reproduce from the
written pose and calibration alone, with a from-scratch projection (not the rig code)."""

import json

import numpy as np
import pytest

from simdata.frame import stable_id
from simdata.generate import GenerateJob, generate
from simdata.roadmap import extract_roadmap


@pytest.fixture(scope="module")
def crossroad(tmp_path_factory):
    root = tmp_path_factory.mktemp("calib") / "data"
    generate(GenerateJob(scene="crossroad", out=root, split="train", frames=10, segments=1, seed=1,
                         render=False), progress=False)
    return root


def _frames(root):
    return [json.loads(p.read_text()) for p in sorted((root / "train" / "00000" / "info").glob("*[0-9].json"))]


def _project_written(points_world, meta):
    """world -> ego with the written pose (ego -> world), ego -> image with the written calibration."""
    R_pose, t_pose = np.asarray(meta["pose"]["rotation"]), np.asarray(meta["pose"]["translation"])
    points_ego = (points_world - t_pose) @ R_pose  # R^T (p - t)
    cam = meta["sensor"]["CAM_FRONT"]
    R_cam, t_cam = np.asarray(cam["extrinsic"]["rotation"]), np.asarray(cam["extrinsic"]["translation"])
    points_cam = (points_ego - t_cam) @ R_cam
    uvw = points_cam @ np.asarray(cam["intrinsic"]["K"]).T
    return uvw[:, :2] / uvw[:, 2:], points_cam[:, 2]


def test_traffic_element_boxes_reproduce_from_written_calibration(crossroad):
    roadmap = extract_roadmap(crossroad / "train" / "00000" / "sumo" / "segment.net.xml")
    by_id = {stable_id("te", te.id): te for te in roadmap.traffic_elements}
    checked = 0
    for meta in _frames(crossroad):
        K = np.asarray(meta["sensor"]["CAM_FRONT"]["intrinsic"]["K"])
        size = np.array([2 * K[0, 2], 2 * K[1, 2]])
        for te in meta["annotation"]["traffic_element"]:
            uv, depth = _project_written(by_id[te["id"]].corners(), meta)
            assert (depth > 0).all()
            expected = np.stack([np.clip(uv.min(0), 0, size), np.clip(uv.max(0), 0, size)])
            assert np.asarray(te["points"]) == pytest.approx(expected, abs=1e-3)
            checked += 1
    assert checked > 0, "the crossroad drive must see traffic elements"


def test_centerlines_reproduce_from_written_pose(crossroad):
    """Every written centerline point lies on a SUMO lane shape once mapped back to the world."""
    roadmap = extract_roadmap(crossroad / "train" / "00000" / "sumo" / "segment.net.xml")
    dense = np.concatenate([
        lane.centerline[:-1, None] + np.linspace(0, 1, 200)[None, :, None] * np.diff(lane.centerline, axis=0)[:, None]
        for lane in roadmap.lanes]).reshape(-1, 3)
    meta = _frames(crossroad)[-1]
    R, t = np.asarray(meta["pose"]["rotation"]), np.asarray(meta["pose"]["translation"])
    for lane in meta["annotation"]["lane_centerline"][:10]:
        points_world = np.asarray(lane["points"])[::25] @ R.T + t
        gap = np.linalg.norm(points_world[:, None] - dense[None], axis=-1).min(axis=1)
        assert gap.max() < 0.05

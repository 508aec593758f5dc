import itertools
import math
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

from simdata.drive import DriveError, drive

NETGENERATE = shutil.which("netgenerate") or str(Path(__file__).resolve().parents[2] / ".venv/bin/netgenerate")


def make_grid(directory: Path) -> Path:
    """3x3 grid, 150 m blocks, signalised (threshold 0 signalises every 3- and 4-way node)."""
    net = directory / "grid.net.xml"
    subprocess.run([NETGENERATE, "--grid", "--grid.number", "3", "--grid.length", "150", "--tls.guess",
                    "--tls.guess.threshold", "0", "--no-turnarounds", "--seed", "1", "-o", str(net)],
                   check=True, capture_output=True)
    return net


@pytest.fixture(scope="module")
def grid(tmp_path_factory) -> Path:
    return make_grid(tmp_path_factory.mktemp("grid"))


@pytest.fixture(scope="module")
def frames(grid, tmp_path_factory):
    return drive(grid, seed=5, n_frames=20, hz=2.0, n_vehicles=20, workdir=tmp_path_factory.mktemp("w"),
                 base_timestamp_us=1_000_000)


def test_frame_count_and_timestamps(frames):
    assert len(frames) == 20
    ts = np.array([f.timestamp for f in frames])
    assert ts[0] == 1_000_000
    np.testing.assert_array_equal(np.diff(ts), 500_000)
    np.testing.assert_allclose(np.diff([f.sim_time for f in frames]), 0.5, atol=1e-9)
    assert all(isinstance(f.timestamp, int) for f in frames)


def test_poses_are_rigid(frames):
    for f in frames:
        t = f.world_SE3_ego
        assert t.shape == (4, 4)
        np.testing.assert_array_equal(t[3], [0, 0, 0, 1])
        r = t[:3, :3]
        np.testing.assert_allclose(r.T @ r, np.eye(3), atol=1e-12)
        assert np.linalg.det(r) == pytest.approx(1.0)


def test_motion_follows_heading(frames):
    moving = 0
    for a, b in itertools.pairwise(frames):
        step_world = b.world_SE3_ego[:3, 3] - a.world_SE3_ego[:3, 3]
        dist = np.linalg.norm(step_world)
        if dist < 1.0:
            continue  # stopped (e.g. at a red light)
        moving += 1
        # the mean heading of the two frames
        step_ego = a.world_SE3_ego[:3, :3].T @ step_world
        step_ego_b = b.world_SE3_ego[:3, :3].T @ step_world
        # mostly along +x of the ego (forward, not backward nor sideways) in both frames
        assert step_ego[0] > 0.7 * dist and step_ego_b[0] > 0.7 * dist
        if abs(math.atan2(a.world_SE3_ego[1, 0], a.world_SE3_ego[0, 0])
               - math.atan2(b.world_SE3_ego[1, 0], b.world_SE3_ego[0, 0])) < 1e-6:
            assert abs(step_ego[1]) < 0.05 * dist  # straight driving: no lateral motion
    assert moving >= 5


def test_lights_and_actors(frames, grid):
    states = frames[0].tls_states
    assert states and all(set(s) <= set("rRyYgGuoOs") for s in states.values())
    assert any(len(f.actors) for f in frames)
    for f in frames:
        assert f.actors.shape[1] == 7
        assert np.all(f.actors[:, 3] > 1.0) and np.all(f.actors[:, 5] > 0.5)
        ego_xy = f.world_SE3_ego[:2, 3]
        assert np.all(np.linalg.norm(f.actors[:, :2] - ego_xy, axis=1) > 1.0)  # ego not among actors


def test_ego_origin_is_box_centre_on_the_road(frames):
    # netgenerate's grid lies in the z = 0 plane, nodes on a 150 m lattice
    for f in frames:
        assert f.world_SE3_ego[2, 3] == pytest.approx(0.0, abs=1e-9)
        x, y = f.world_SE3_ego[:2, 3]
        assert -10 < x < 310 and -10 < y < 310


def test_deterministic(grid, frames, tmp_path):
    again = drive(grid, seed=5, n_frames=20, hz=2.0, n_vehicles=20, workdir=tmp_path,
                  base_timestamp_us=1_000_000)
    assert len(again) == len(frames)
    for a, b in zip(frames, again):
        assert a.timestamp == b.timestamp and a.sim_time == b.sim_time
        np.testing.assert_array_equal(a.world_SE3_ego, b.world_SE3_ego)
        np.testing.assert_array_equal(a.actors, b.actors)
        assert a.tls_states == b.tls_states


def test_other_seed_differs(grid, frames, tmp_path):
    other = drive(grid, seed=6, n_frames=20, hz=2.0, n_vehicles=20, workdir=tmp_path,
                  base_timestamp_us=1_000_000)
    assert any(not np.array_equal(a.world_SE3_ego, b.world_SE3_ego) for a, b in zip(frames, other))


def test_hz_must_fit_steps(grid, tmp_path):
    with pytest.raises(ValueError, match="hz"):
        drive(grid, seed=1, n_frames=2, hz=3.0, workdir=tmp_path)


def test_errors_name_the_net(tmp_path):
    bad = tmp_path / "broken.net.xml"
    bad.write_text("<net>")
    with pytest.raises(DriveError, match="broken.net.xml"):
        drive(bad, seed=1, n_frames=2, workdir=tmp_path)
    empty = tmp_path / "missing.net.xml"
    with pytest.raises(DriveError, match="missing.net.xml"):
        drive(empty, seed=1, n_frames=2, workdir=tmp_path)


# --------------------------------------------------------------------------- where the ego starts

def _preset_net(name: str, workdir: Path, index: int = 0):
    import sumolib

    from simdata.config import load_scene, sample_segment
    from simdata.generate import segment_seed
    from simdata.network import build_network

    params = sample_segment(load_scene(name), np.random.default_rng(segment_seed(0, "train", index)))
    return sumolib.net.readNet(str(build_network(params, workdir)), withInternal=True)


@pytest.mark.parametrize("preset,feature", [("crossroad", "C"), ("roundabout", "R"), ("highway_merge", "M"),
                                            ("fork", "D")])
def test_ego_starts_before_the_feature_with_road_behind(preset, feature, tmp_path):
    from simdata.drive import ROAD_BEHIND_M, choose_ego_route, ego_start_on_route, is_feature

    net = _preset_net(preset, tmp_path)
    route = choose_ego_route(net, np.random.default_rng(1))
    cut, pos, ahead = ego_start_on_route(net, route, 20.0)
    assert route[-len(cut):] == cut and 0.0 <= pos <= net.getEdge(cut[0]).getLength()
    assert ahead == pytest.approx(20.0, abs=0.5)  # the approaches are long enough for both constraints
    first = next(net.getEdge(e).getToNode() for e in route if is_feature(net.getEdge(e).getToNode()))
    assert first.getID().startswith(feature)
    behind = sum(net.getEdge(e).getLength() for e in route[: len(route) - len(cut)]) + pos - 2.5  # box centre
    assert behind >= ROAD_BEHIND_M
    # asked to start further back than the route allows: the road behind wins, the feature stays ahead
    _, _, ahead_far = ego_start_on_route(net, route, 1000.0)
    assert 0.0 < ahead_far < 1000.0
    # a negative start is past the feature: it is behind the ego
    cut_past, _, behind_by = ego_start_on_route(net, route, -30.0)
    assert behind_by == pytest.approx(-30.0, abs=0.5) and len(cut_past) < len(cut)


def test_features_are_junctions_merges_and_forks_not_plain_road(tmp_path):
    from simdata.drive import is_feature

    straight = _preset_net("straight", tmp_path / "s")
    assert not [n.getID() for n in straight.getNodes() if is_feature(n)]  # the lane drop is not a node feature
    cross = _preset_net("crossroad", tmp_path / "c")
    assert [n.getID() for n in cross.getNodes() if is_feature(n)] == ["C"]


@pytest.mark.parametrize("preset", ["crossroad", "t_junction", "roundabout"])
def test_junction_families_show_their_junction_and_road_behind(preset, tmp_path):
    """Every frame of the first frames of a drive holds a connector lane and road behind the ego."""
    import json

    from simdata.generate import GenerateJob, generate

    generate(GenerateJob(scene=preset, out=tmp_path, split="train", frames=3, segments=1, seed=2, render=False),
             progress=False)
    metas = sorted((tmp_path / "train" / "00000" / "info").glob("*[0-9].json"))
    assert len(metas) == 3
    for path in metas:
        lanes = json.loads(path.read_text())["annotation"]["lane_centerline"]
        assert any(lane["is_intersection_or_connector"] for lane in lanes), path.name
        assert min(p[0] for lane in lanes for p in lane["points"]) < -40.0, path.name  # lanes under the rear cameras

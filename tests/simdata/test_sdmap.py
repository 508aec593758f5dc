"""sdmap.json: the release's layout, in the global frame, drawn from the segment's SUMO network."""

import json
from pathlib import Path

import numpy as np
import pytest
from shapely.geometry import LineString, Point, Polygon

from simdata.layout import info_paths, sdmap_path
from simdata.sdmap import SD_MAP_CATEGORIES, ego_sdmap, read_sdmap
from simdata.validate import validate


def _frames(root: Path):
    data_dict = json.loads((root / "data_dict_subset_B.json").read_text())
    for split, segments in data_dict.items():
        for seg, frames in segments.items():
            for name in frames:
                yield root / split / seg, name[: -len(".json")]


def _pose(meta: dict) -> np.ndarray:
    pose = np.eye(4)
    pose[:3, :3], pose[:3, 3] = meta["pose"]["rotation"], meta["pose"]["translation"]
    return pose


def test_every_segment_has_the_release_layout(tiny_dataset):
    for seg_dir in sorted(p for p in (tiny_dataset / "val").iterdir()):
        raw = json.loads(sdmap_path(seg_dir).read_text())
        assert isinstance(raw, list) and raw
        assert all(set(e) == {"points", "category"} and e["category"] in SD_MAP_CATEGORIES for e in raw)
        elements = read_sdmap(sdmap_path(seg_dir))
        assert {e["category"] for e in elements} == set(SD_MAP_CATEGORIES)  # the tiny crossroad has crosswalks
        assert all(e["points"].ndim == 2 and e["points"].shape[1] == 2 for e in elements)
        # a two-way road is one polyline: no road runs along another one
        roads = [LineString(e["points"]) for e in elements if e["category"] == "road"]
        for i, a in enumerate(roads):
            for b in roads[i + 1:]:
                assert a.intersection(b.buffer(0.5)).length < 1.0


def test_sdmap_is_in_the_global_frame_of_the_poses(tiny_dataset):
    """Brought into each frame's ego frame as the devkit does, the SD map lies on the frame's own
    ground truth: the ego drives along an SD road, every SD cross walk inside the crop lies in an
    annotated pedestrian crossing."""
    checked = 0
    for seg_dir, ts in _frames(tiny_dataset):
        cl_path, ls_path = info_paths(seg_dir, ts)
        cl, ls = json.loads(cl_path.read_text()), json.loads(ls_path.read_text())
        local = ego_sdmap(read_sdmap(sdmap_path(seg_dir)), _pose(cl))
        road_gap = min(LineString(p).distance(Point(0.0, 0.0)) for p in local["road"])
        assert road_gap < 8.0  # the ego's lane runs beside the road's node-to-node line
        crossings = [Polygon(np.asarray(a["points"])[:, :2]) for a in ls["annotation"]["area"] if a["category"] == 1]
        for line in local["cross_walk"]:
            mid = LineString(line).interpolate(0.5, normalized=True)
            if abs(mid.x) < 48 and abs(mid.y) < 23:
                assert any(poly.buffer(0.2).contains(mid) for poly in crossings), (cl_path, line)
                checked += 1
        for lines in local.values():
            for line in lines:
                assert (np.abs(line) <= [50 + 1e-9, 25 + 1e-9]).all()  # clipped to SD_MAP_RANGE
    assert checked > 0


def test_ego_sdmap_matches_the_devkit_formula():
    pose = np.eye(4)
    yaw = 0.3
    pose[:2, :2] = [[np.cos(yaw), -np.sin(yaw)], [np.sin(yaw), np.cos(yaw)]]
    pose[:3, 3] = [100.0, 50.0, 2.0]
    world = np.array([[100.0, 50.0], [100 + 10 * np.cos(yaw), 50 + 10 * np.sin(yaw)], [400.0, 50.0]])
    out = ego_sdmap([{"points": world, "category": "road"}], pose)
    (line,) = out["road"]
    np.testing.assert_allclose(line[:2], [[0.0, 0.0], [10.0, 0.0]], atol=1e-9)  # 10 m straight ahead
    # (400, 50) is 300 m east of the ego: (300 cos yaw, -300 sin yaw) in its frame; the segment
    # from (10, 0) towards it leaves the crop at x = 50
    end = np.array([300 * np.cos(yaw), -300 * np.sin(yaw)])
    assert line[-1, 0] == pytest.approx(50.0)
    assert line[-1, 1] == pytest.approx(end[1] * (50 - 10) / (end[0] - 10))
    assert out["cross_walk"] == [] and out["side_walk"] == []
    with pytest.raises(ValueError, match=r"\(4, 4\)"):
        ego_sdmap([], np.eye(3))


@pytest.mark.parametrize(("content", "message"), [
    ('{"points": []}', "expected a list"),
    ('[{"points": [[0, 0], [1, 1]], "category": "lane"}]', r"\[0\]\.category: expected one of"),
    ('[{"points": [[0, 0, 0], [1, 1, 1]], "category": "road"}]', r"\[0\]\.points: expected \(N >= 2, 2\)"),
    ('[{"points": [[0, 0]], "category": "road"}]', r"\[0\]\.points"),
    ('[{"category": "road"}]', r"\[0\]: expected \{points, category\}"),
])
def test_read_sdmap_names_the_file_and_the_entry(tmp_path, content, message):
    path = tmp_path / "sdmap.json"
    path.write_text(content)
    with pytest.raises(ValueError, match=message) as info:
        read_sdmap(path)
    assert str(path) in str(info.value)


def test_validate_finds_an_sdmap_in_the_wrong_frame(tiny_dataset, tmp_path):
    import shutil

    root = tmp_path / "data"
    shutil.copytree(tiny_dataset, root)
    assert validate(root).ok
    seg_dir, _ = next(_frames(root))
    # the SD map 500 m off, as if written in another frame than the poses'
    moved = [{"points": (e["points"] + 500.0).tolist(), "category": e["category"]}
             for e in read_sdmap(sdmap_path(seg_dir))]
    sdmap_path(seg_dir).write_text(json.dumps(moved))
    problems = [p for p in validate(root).problems if "sdmap.json" in p]
    assert any("from every SD road" in p for p in problems), problems
    sdmap_path(seg_dir).write_text('[{"points": [[0, 0]], "category": "road"}]')
    assert any("[0].points" in p for p in validate(root).problems)

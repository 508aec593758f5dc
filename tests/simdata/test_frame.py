import math
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

from simdata.frame import FrameAnnotation, annotate, stable_id
from simdata.geometry import rotation_from_yaw_pitch, se3, transform_points
from simdata.records import (
    Area,
    AreaCategory,
    EgoFrame,
    Lane,
    LanelineType,
    RoadMap,
    StopLine,
    TEAttribute,
    TECategory,
    TrafficElement,
)
from simdata.rig import Rig

XR, YR = (-51.2, 51.2), (-25.6, 25.6)
# a non-trivial ego pose: everything below is written in ego coordinates and moved to the world
WORLD_SE3_EGO = se3(rotation_from_yaw_pitch(math.radians(120.0)), np.array([1000.0, -500.0, 12.0]))
RIG = Rig.nuscenes()


def to_world(points_ego) -> np.ndarray:
    return transform_points(WORLD_SE3_EGO, np.asarray(points_ego, dtype=np.float64))


def make_lane(lane_id: str, centerline_ego, width: float = 3.2, connector: bool = False) -> Lane:
    c = np.asarray(centerline_ego, dtype=np.float64)
    tangent = np.gradient(c[:, :2], axis=0)
    tangent /= np.linalg.norm(tangent, axis=1, keepdims=True)
    left = np.column_stack([-tangent[:, 1], tangent[:, 0], np.zeros(len(c))])
    return Lane(id=lane_id, centerline=to_world(c), left_laneline=to_world(c + left * width / 2),
                right_laneline=to_world(c - left * width / 2), left_type=LanelineType.DASH,
                right_type=LanelineType.SOLID, is_intersection_or_connector=connector, width=width,
                speed=13.9, edge_id=lane_id.split("_")[0])


def straight(x0, x1, y=0.0, n=5):
    return np.column_stack([np.linspace(x0, x1, n), np.full(n, y), np.zeros(n)])


def make_te(te_id, centre_ego, normal_ego, *, category=TECategory.TRAFFIC_LIGHT, lane_ids=(), tls_id="J",
            link_indices=(0,), attribute=TEAttribute.UNKNOWN, size=(0.4, 1.0)) -> TrafficElement:
    normal_world = WORLD_SE3_EGO[:3, :3] @ np.asarray(normal_ego, dtype=np.float64)
    return TrafficElement(id=te_id, category=category, attribute=attribute,
                          center=to_world([centre_ego])[0], normal=normal_world, width=size[0],
                          height=size[1], lane_ids=lane_ids, tls_id=tls_id if category == 1 else "",
                          link_indices=link_indices if category == 1 else ())


U_SHAPE = np.array([[0.0, 0, 0], [0, 40, 0], [10, 40, 0], [10, 0, 0]])


@pytest.fixture(scope="module")
def roadmap() -> RoadMap:
    lanes = (
        make_lane("long_0", straight(-100, 100, y=-8.0)),        # 0: crosses both ends
        make_lane("u_0", U_SHAPE),                               # 1: leaves and re-enters
        make_lane("a_0", straight(-40, -10, y=4.0)),             # 2: inside
        make_lane("b_0", straight(-10, 10, y=4.0), connector=True),  # 3: inside
        make_lane("c_0", straight(10, 40, y=4.0)),               # 4: inside
        make_lane("d_0", straight(40, 80, y=4.0)),               # 5: starts inside, ends outside
        make_lane("e_0", straight(80, 120, y=4.0)),              # 6: outside
        make_lane("g_0", straight(-120, -80, y=12.0)),           # 7: outside
        make_lane("h_0", straight(-80, -30, y=12.0)),            # 8: starts outside
    )
    edges = ((2, 3), (3, 4), (4, 5), (5, 6), (7, 8), (1, 3), (3, 1))
    areas = (
        Area("cross_0", AreaCategory.PEDESTRIAN_CROSSING,
             to_world([[45, -3, 0], [60, -3, 0], [60, 3, 0], [45, 3, 0], [45, -3, 0]])),
        Area("boundary_0", AreaCategory.ROAD_BOUNDARY, to_world(straight(-200, 0, y=-20.0))),
        Area("far_0", AreaCategory.ROAD_BOUNDARY, to_world(straight(200, 300, y=0.0))),
    )
    stops = (StopLine("stop_c_0", "c_0", to_world([[40, 2.4, 0], [40, 5.6, 0]])),
             StopLine("stop_edge", "x", to_world([[0, 24, 0], [0, 27, 0]])))
    tes = (
        make_te("tl_ahead", [31.7, 0.0, 1.55], [-1, 0, 0], lane_ids=("b_0", "c_0")),
        make_te("tl_behind", [-20.0, 0.0, 3.0], [1, 0, 0], lane_ids=("a_0",)),
        make_te("sign_away", [25.0, 3.0, 2.0], [1, 0, 0], category=TECategory.ROAD_SIGN,
                attribute=TEAttribute.TURN_LEFT, lane_ids=("c_0",)),
        make_te("sign_ahead", [25.0, -3.0, 2.0], [-1, 0, 0], category=TECategory.ROAD_SIGN,
                attribute=TEAttribute.TURN_LEFT, lane_ids=("long_0",), size=(0.8, 0.8)),
        make_te("tl_far", [100.0, 0.0, 3.0], [-1, 0, 0]),
        make_te("tl_side", [5.0, 30.0, 3.0], [0, -1, 0]),
    )
    return RoadMap(lanes=lanes, lane_edges=edges, areas=areas, stop_lines=stops, traffic_elements=tes)


@pytest.fixture(scope="module")
def ann(roadmap) -> FrameAnnotation:
    ego = EgoFrame(timestamp=1, world_SE3_ego=WORLD_SE3_EGO, tls_states={"J": "Grr"}, sim_time=0.0)
    return annotate(roadmap, ego, RIG)


def _lane_ids(roadmap, name, pieces):
    return [stable_id("lane", name, k) for k in range(pieces)]


def _index(ann, lane_id):
    return [lane["id"] for lane in ann.centerline["lane_centerline"]].index(lane_id)


def test_shapes_and_types(ann):
    c, ls = ann.centerline, ann.lanesegment
    n, k = len(c["lane_centerline"]), len(c["traffic_element"])
    assert c["topology_lclc"].shape == (n, n) and c["topology_lclc"].dtype == np.int8
    assert c["topology_lcte"].shape == (n, k) and c["topology_lcte"].dtype == np.int8
    for lane in c["lane_centerline"]:
        assert isinstance(lane["id"], str) and lane["points"].shape == (201, 3)
        assert isinstance(lane["is_intersection_or_connector"], bool)
        p = lane["points"]
        assert np.all((p[:, 0] >= XR[0]) & (p[:, 0] <= XR[1]) & (p[:, 1] >= YR[0]) & (p[:, 1] <= YR[1]))
    assert len(ls["lane_segment"]) == n
    for seg in ls["lane_segment"]:
        for key in ("centerline", "left_laneline", "right_laneline"):
            assert seg[key].shape == (10, 3)
        assert (seg["left_laneline_type"], seg["right_laneline_type"]) == (2, 1)
    np.testing.assert_array_equal(ls["topology_lsls"], c["topology_lclc"])
    np.testing.assert_array_equal(ls["topology_lste"], c["topology_lcte"])
    ids = [e["id"] for e in c["lane_centerline"] + c["traffic_element"] + ls["area"] + ls["stop_line"]]
    assert len(set(ids)) == len(ids)


def test_straight_lane_clipped_exactly(ann):
    lane = ann.centerline["lane_centerline"][0]
    assert lane["id"] == stable_id("lane", "long_0", 0)
    p = lane["points"]
    assert p[0, 0] == -51.2 and p[-1, 0] == 51.2
    np.testing.assert_allclose(p[:, 1], -8.0, atol=1e-9)
    np.testing.assert_allclose(np.diff(p[:, 0]), 102.4 / 200, atol=1e-9)
    np.testing.assert_allclose(p[::20, 0], np.linspace(-51.2, 51.2, 11), atol=1e-9)  # val's 11 points
    seg = ann.lanesegment["lane_segment"][0]
    np.testing.assert_allclose(seg["left_laneline"][:, 1], -6.4, atol=1e-9)
    np.testing.assert_allclose(seg["right_laneline"][[0, -1], 0], [-51.2, 51.2], atol=1e-9)


def test_u_lane_gives_two_pieces(ann, roadmap):
    first, second = _lane_ids(roadmap, "u_0", 2)
    a = ann.centerline["lane_centerline"][_index(ann, first)]["points"]
    b = ann.centerline["lane_centerline"][_index(ann, second)]["points"]
    np.testing.assert_allclose(a[[0, -1]], [[0, 0, 0], [0, 25.6, 0]], atol=1e-9)
    np.testing.assert_allclose(b[[0, -1]], [[10, 25.6, 0], [10, 0, 0]], atol=1e-9)


def test_topology_restricted(ann, roadmap):
    topo = ann.centerline["topology_lclc"]
    ids = {name: stable_id("lane", name, 0) for name in ("a_0", "b_0", "c_0", "d_0")}
    u_first, u_second = _lane_ids(roadmap, "u_0", 2)
    expected = {(ids["a_0"], ids["b_0"]), (ids["b_0"], ids["c_0"]), (ids["c_0"], ids["d_0"]),
                (u_second, ids["b_0"]), (ids["b_0"], u_first)}
    names = [lane["id"] for lane in ann.centerline["lane_centerline"]]
    got = {(names[i], names[j]) for i, j in zip(*np.nonzero(topo), strict=True)}
    assert got == expected  # d->e (e outside) and g->h (g outside) are gone
    assert stable_id("lane", "e_0", 0) not in names and stable_id("lane", "g_0", 0) not in names
    assert stable_id("lane", "h_0", 0) in names


def test_traffic_elements(ann):
    tes = {te["id"]: te for te in ann.centerline["traffic_element"]}
    assert set(tes) == {stable_id("te", "tl_ahead"), stable_id("te", "sign_ahead")}
    ahead = tes[stable_id("te", "tl_ahead")]
    assert ahead["category"] == 1 and ahead["attribute"] == int(TEAttribute.GREEN)
    assert ahead["points"].shape == (2, 2)
    centre = ahead["points"].mean(axis=0)
    np.testing.assert_allclose(centre, [800, 450], atol=1e-6)  # 30 m straight ahead at camera height
    width, height = ahead["points"][1] - ahead["points"][0]
    assert width == pytest.approx(RIG.front.K[0, 0] * 0.4 / 30.0)
    assert height == pytest.approx(RIG.front.K[1, 1] * 1.0 / 30.0)
    sign = tes[stable_id("te", "sign_ahead")]
    assert sign["attribute"] == int(TEAttribute.TURN_LEFT) and sign["points"].mean(axis=0)[0] > 800
    assert [t["id"] for t in ann.lanesegment["traffic_element"]] == list(tes)


def test_lcte_follows_lane_ids(ann):
    names = [lane["id"] for lane in ann.centerline["lane_centerline"]]
    te_ids = [te["id"] for te in ann.centerline["traffic_element"]]
    lcte = ann.centerline["topology_lcte"]
    got = {(names[i], te_ids[j]) for i, j in zip(*np.nonzero(lcte), strict=True)}
    assert got == {(stable_id("lane", "b_0", 0), stable_id("te", "tl_ahead")),
                   (stable_id("lane", "c_0", 0), stable_id("te", "tl_ahead")),
                   (stable_id("lane", "long_0", 0), stable_id("te", "sign_ahead"))}


def test_light_colour_follows_state(roadmap):
    for state, colour in (("rGG", TEAttribute.RED), ("yrr", TEAttribute.YELLOW), ("", TEAttribute.UNKNOWN)):
        ego = EgoFrame(timestamp=1, world_SE3_ego=WORLD_SE3_EGO, tls_states={"J": state}, sim_time=0.0)
        tes = annotate(roadmap, ego, RIG).centerline["traffic_element"]
        light = next(te for te in tes if te["id"] == stable_id("te", "tl_ahead"))
        assert light["attribute"] == int(colour)


def test_areas_and_stop_lines(ann):
    areas = {a["id"]: a for a in ann.lanesegment["area"]}
    assert set(areas) == {stable_id("area", "cross_0", 0), stable_id("area", "boundary_0", 0)}
    crossing = areas[stable_id("area", "cross_0", 0)]
    assert crossing["category"] == 1 and crossing["points"].shape == (20, 3)
    assert crossing["points"][:, 0].max() == pytest.approx(51.2) and crossing["points"][:, 0].min() >= 45 - 1e-9
    np.testing.assert_allclose(crossing["points"][0], crossing["points"][-1])
    boundary = areas[stable_id("area", "boundary_0", 0)]["points"]
    assert boundary.shape == (20, 3) and boundary[0, 0] == -51.2
    stops = {s["id"]: s["points"] for s in ann.lanesegment["stop_line"]}
    assert set(stops) == {stable_id("stop", "stop_c_0", 0), stable_id("stop", "stop_edge", 0)}
    np.testing.assert_allclose(stops[stable_id("stop", "stop_edge", 0)], [[0, 24, 0], [0, 25.6, 0]], atol=1e-9)


def test_deterministic_and_empty(roadmap, ann):
    ego = EgoFrame(timestamp=1, world_SE3_ego=WORLD_SE3_EGO, tls_states={"J": "Grr"}, sim_time=0.0)
    again = annotate(roadmap, ego, RIG)
    assert [x["id"] for x in again.centerline["lane_centerline"]] == \
        [x["id"] for x in ann.centerline["lane_centerline"]]
    far = EgoFrame(timestamp=1, world_SE3_ego=se3(np.eye(3), np.array([1e5, 0, 0])), tls_states={},
                   sim_time=0.0)
    empty = annotate(roadmap, far, RIG)
    assert empty.centerline["lane_centerline"] == [] and empty.centerline["topology_lclc"].shape == (0, 0)
    assert empty.centerline["topology_lcte"].shape == (0, 0)
    with pytest.raises(ValueError, match=r"\(4, 4\)"):
        annotate(roadmap, EgoFrame(timestamp=1, world_SE3_ego=np.eye(3), tls_states={}, sim_time=0.0), RIG)


# --------------------------------------------------------------------------- real SUMO network


@pytest.fixture(scope="module")
def real(tmp_path_factory):
    roadmap_mod = pytest.importorskip("simdata.roadmap")
    from simdata.drive import drive

    netgenerate = shutil.which("netgenerate") or str(Path(__file__).resolve().parents[2] / ".venv/bin/netgenerate")
    d = tmp_path_factory.mktemp("frame_grid")
    net = d / "grid.net.xml"
    subprocess.run([netgenerate, "--grid", "--grid.number", "3", "--grid.length", "150", "--tls.guess",
                    "--tls.guess.threshold", "0", "--no-turnarounds", "--seed", "1", "-o", str(net)],
                   check=True, capture_output=True)
    roadmap = roadmap_mod.extract_roadmap(net)
    frames = drive(net, seed=4, n_frames=60, workdir=d)
    return roadmap, [annotate(roadmap, f, RIG) for f in frames]


def test_real_grid(real):
    _roadmap, anns = real
    assert len(anns) == 60
    n_te = n_edges = 0
    for ann in anns:
        lanes = ann.centerline["lane_centerline"]
        assert lanes
        ids = [lane["id"] for lane in lanes]
        assert len(set(ids)) == len(ids)
        for lane in lanes:
            p = lane["points"]
            assert np.all((p[:, 0] >= XR[0]) & (p[:, 0] <= XR[1]) & (p[:, 1] >= YR[0]) & (p[:, 1] <= YR[1]))
            assert np.all(np.abs(p[:, 2]) < 1e-6)  # flat grid, level ego
        topo = ann.centerline["topology_lclc"]
        for i, j in zip(*np.nonzero(topo), strict=True):
            gap = np.linalg.norm(lanes[i]["points"][-1] - lanes[j]["points"][0])
            assert gap < 1.0  # edges join lane ends to lane starts
        n_edges += int(topo.sum())
        n_te += len(ann.centerline["traffic_element"])
        for te in ann.centerline["traffic_element"]:
            (u0, v0), (u1, v1) = te["points"]
            assert 0 <= u0 < u1 <= 1600 and 0 <= v0 < v1 <= 900
    assert n_edges > 0 and n_te > 0


def test_boundary_slivers_are_dropped_whole_short_lanes_kept():
    """A lane that pokes 5 cm into the range leaves no sliver; a 0.5 m lane inside is kept."""

    def lane(lane_id, x0, x1, y):
        c = np.array([[x0, y, 0.0], [x1, y, 0.0]])
        return Lane(lane_id, c, c + [0, 1.6, 0], c - [0, 1.6, 0], 2, 1, False, 3.2, 13.9, lane_id)

    roadmap = RoadMap(lanes=(lane("poke", 51.15, 80.0, 0.0), lane("short", 10.0, 10.5, 5.0)), lane_edges=())
    ego = EgoFrame(timestamp=0, world_SE3_ego=se3(np.eye(3), np.zeros(3)), tls_states={}, sim_time=0.0)
    ann = annotate(roadmap, ego, Rig.nuscenes())
    assert len(ann.centerline["lane_centerline"]) == 1
    assert np.asarray(ann.centerline["lane_centerline"][0]["points"])[0, 0] == pytest.approx(10.0)


def test_lanelines_are_clipped_exactly_when_a_lane_crosses_the_boundary_obliquely():
    """A lane crossing x = 51.2 at 45 degrees: both lanelines end on the boundary, none beyond it."""
    c = np.array([[0.0, -20.0, 0.0], [80.0, 60.0, 0.0]])  # heading 45 degrees, crosses y = 25.6 first
    n = np.array([-1.0, 1.0, 0.0]) / np.sqrt(2) * 1.75
    lane = Lane("diag", c, c + n, c - n, 2, 1, False, 3.5, 13.9, "diag")
    ego = EgoFrame(timestamp=0, world_SE3_ego=se3(np.eye(3), np.zeros(3)), tls_states={}, sim_time=0.0)
    ann = annotate(RoadMap(lanes=(lane,), lane_edges=()), ego, Rig.nuscenes())
    (seg,) = ann.lanesegment["lane_segment"]
    for key in ("centerline", "left_laneline", "right_laneline"):
        pts = np.asarray(seg[key])
        assert pts[:, 0].max() <= 51.2 + 1e-9 and pts[:, 1].max() <= 25.6 + 1e-9, key
        assert pts[-1, 1] == pytest.approx(25.6, abs=1e-6) or pts[-1, 0] == pytest.approx(51.2, abs=1e-6), key


def test_boundary_and_crossing_slivers_at_the_crop_edge_are_dropped():
    from simdata.records import Area

    edge = Area("boundary_0", 2, [[51.1, 0.0, 0.0], [60.0, 0.0, 0.0]])  # 0.1 m inside the range
    inner = Area("boundary_1", 2, [[10.0, 0.0, 0.0], [10.5, 0.0, 0.0]])  # whole, 0.5 m: kept
    crossing = Area("c0", 1, [[51.0, 0, 0], [53, 0, 0], [53, 2, 0], [51, 2, 0], [51.0, 0, 0]])  # 0.4 m^2 inside
    ego = EgoFrame(timestamp=0, world_SE3_ego=se3(np.eye(3), np.zeros(3)), tls_states={}, sim_time=0.0)
    ann = annotate(RoadMap(lanes=(), lane_edges=(), areas=(edge, inner, crossing)), ego, Rig.nuscenes())
    assert [a["id"] for a in ann.lanesegment["area"]] == [stable_id("area", "boundary_1", 0)]


def test_occluded_traffic_elements_are_dropped_with_their_lcte_columns():
    from simdata.records import TrafficElement

    c = np.array([[0.0, 0.0, 0.0], [60.0, 0.0, 0.0]])
    lane = Lane("l0", c, c + [0, 1.6, 0], c - [0, 1.6, 0], 1, 1, False, 3.2, 13.9, "e0")
    signs = tuple(TrafficElement(f"s{k}", 2, 4, [30.0, y, 3.0], [-1.0, 0, 0], 1.0, 1.0, ("l0",))
                  for k, y in enumerate((-3.0, 3.0)))
    roadmap = RoadMap(lanes=(lane,), lane_edges=(), traffic_elements=signs)
    ego = EgoFrame(timestamp=0, world_SE3_ego=se3(np.eye(3), np.zeros(3)), tls_states={}, sim_time=0.0)
    both = annotate(roadmap, ego, Rig.nuscenes())
    assert len(both.centerline["traffic_element"]) == 2
    one = annotate(roadmap, ego, Rig.nuscenes(), visibility={"s0": 0.9, "s1": 0.1})
    assert [t["id"] for t in one.centerline["traffic_element"]] == [stable_id("te", "s0")]
    assert np.asarray(one.centerline["topology_lcte"]).shape == (1, 1)
    assert np.asarray(one.lanesegment["topology_lste"]).shape == (1, 1)

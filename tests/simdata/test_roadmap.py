"""simdata.roadmap on real SUMO networks (netgenerate / netconvert, no mocks)."""

from __future__ import annotations

import itertools
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import sumolib
from shapely.geometry import Polygon

from simdata.records import AreaCategory, LanelineType, TEAttribute, TECategory, TrafficElement
from simdata.roadmap import extract_roadmap, light_attribute, read_net
from simdata.roadmap.lanes import is_degenerate, is_vehicle_lane
from simdata.roadmap.topology import bypass_lanes

BIN = Path(sys.executable).parent

CROSSROAD_NODES = """<nodes>
  <node id="C" x="0" y="0" type="traffic_light"/>
  <node id="N" x="0" y="100"/> <node id="S" x="0" y="-100"/>
  <node id="E" x="100" y="0"/> <node id="W" x="-100" y="0"/>
</nodes>"""
CROSSROAD_EDGES = "<edges>" + "".join(
    f'<edge id="{a}{b}" from="{a}" to="{b}" numLanes="2" speed="13.9"/>'
    for leg in "NSEW" for a, b in ((leg, "C"), ("C", leg))) + "</edges>"
# West approach loses its left turn (W -> C -> N): it must get a NO_LEFT_TURN sign.
CROSSROAD_CONNECTIONS = '<connections><delete from="WC" to="CN"/></connections>'

STRAIGHT_NODES = """<nodes>
  <node id="A" x="0" y="0"/> <node id="B" x="100" y="0" type="priority"/> <node id="C" x="200" y="0"/>
</nodes>"""
STRAIGHT_EDGES = """<edges>
  <edge id="AB" from="A" to="B" numLanes="2"/> <edge id="BC" from="B" to="C" numLanes="2"/>
</edges>"""


T_NODES = """<nodes>
  <node id="C" x="0" y="0" type="priority"/> <node id="W" x="-100" y="0"/> <node id="E" x="100" y="0"/>
  <node id="S" x="0" y="-100"/>
</nodes>"""
T_EDGES = "<edges>" + "".join(
    f'<edge id="{a}{b}" from="{a}" to="{b}" numLanes="2" priority="{p}"/>'
    for leg, p in (("W", 2), ("E", 2), ("S", 1)) for a, b in ((leg, "C"), ("C", leg))) + "</edges>"


def _run(tool: str, *args: str, cwd: Path) -> None:
    subprocess.run([str(BIN / tool), *args], cwd=cwd, check=True, capture_output=True)


def _netconvert(workdir: Path, nodes: str, edges: str, connections: str | None = None) -> Path:
    workdir.mkdir(parents=True, exist_ok=True)
    (workdir / "n.nod.xml").write_text(nodes)
    (workdir / "e.edg.xml").write_text(edges)
    args = ["-n", "n.nod.xml", "-e", "e.edg.xml", "-o", "net.net.xml", "--seed", "1", "--no-turnarounds"]
    if connections:
        (workdir / "c.con.xml").write_text(connections)
        args += ["-x", "c.con.xml"]
    _run("netconvert", *args, cwd=workdir)
    return workdir / "net.net.xml"


@pytest.fixture(scope="module")
def nets(tmp_path_factory) -> dict[str, Path]:
    root = tmp_path_factory.mktemp("roadmap_nets")
    (root / "grid").mkdir()
    _run("netgenerate", "--grid", "--grid.number", "3", "--grid.length", "100", "--default.lanenumber", "2",
         "--tls.guess", "--crossings.guess", "--sidewalks.guess", "--no-turnarounds", "--seed", "1",
         "-o", "net.net.xml", cwd=root / "grid")
    return {
        "grid": root / "grid" / "net.net.xml",
        "crossroad": _netconvert(root / "crossroad", CROSSROAD_NODES, CROSSROAD_EDGES, CROSSROAD_CONNECTIONS),
        "straight": _netconvert(root / "straight", STRAIGHT_NODES, STRAIGHT_EDGES),
        "t_priority": _netconvert(root / "t_priority", T_NODES, T_EDGES),
    }


@pytest.fixture(scope="module")
def maps(nets):
    return {name: extract_roadmap(path) for name, path in nets.items()}


def _direction(points: np.ndarray, k: int) -> np.ndarray:
    d = points[min(k + 1, len(points) - 1), :2] - points[max(min(k, len(points) - 2), 0), :2]
    return d / np.linalg.norm(d)


# ----------------------------------------------------------------------------- lanes


def test_grid_lane_counts_exclude_sidewalks(nets, maps):
    rm, net = maps["grid"], read_net(nets["grid"])
    normal = [lane for lane in rm.lanes if not lane.is_intersection_or_connector]
    internal = [lane for lane in rm.lanes if lane.is_intersection_or_connector]
    assert len(normal) == 2 * len(net.getEdges(withInternal=False))  # lane 0 of every edge is a sidewalk
    assert all(not lane.id.endswith("_0") for lane in normal)
    sumo_internal = [sl for e in net.getEdges() if e.getFunction() == "internal" for sl in e.getLanes()
                     if is_vehicle_lane(sl) and not is_degenerate(sl)]
    assert len(internal) == len(sumo_internal) > 0
    assert all(lane.id.startswith(":") for lane in internal)
    assert [lane.id for lane in rm.lanes] == sorted(lane.id for lane in rm.lanes)


def test_laneline_types(maps):
    rm = maps["crossroad"]
    for lane in rm.lanes:
        if lane.is_intersection_or_connector:
            assert (lane.left_type, lane.right_type) == (LanelineType.NONE, LanelineType.NONE)
        elif lane.id.endswith("_0"):  # rightmost: road edge right, same-direction neighbour left
            assert (lane.left_type, lane.right_type) == (LanelineType.DASH, LanelineType.SOLID)
        else:  # innermost: opposite direction on the left
            assert (lane.left_type, lane.right_type) == (LanelineType.SOLID, LanelineType.DASH)
    grid_rightmost = [lane for lane in maps["grid"].lanes if lane.id.endswith("_1") and ":" not in lane.id]
    assert all(lane.right_type == LanelineType.SOLID for lane in grid_rightmost)  # sidewalk is not a lane


@pytest.mark.parametrize("name", ["grid", "crossroad", "straight"])
def test_left_laneline_is_left(maps, name):
    for lane in maps[name].lanes:
        c = lane.centerline
        for k in range(len(c) - 1):
            d = _direction(c, k)
            for border, sign in ((lane.left_laneline, 1.0), (lane.right_laneline, -1.0)):
                v = border[k, :2] - c[k, :2]
                assert sign * (d[0] * v[1] - d[1] * v[0]) > 0, lane.id
                assert np.linalg.norm(v) >= 0.5 * lane.width - 1e-6
        np.testing.assert_allclose(lane.left_laneline[:, 2], c[:, 2])


# ----------------------------------------------------------------------------- topology


@pytest.mark.parametrize("name", ["grid", "crossroad", "straight", "t_priority"])
def test_every_edge_is_geometrically_continuous(maps, name):
    rm = maps[name]
    assert rm.lane_edges
    for i, j in rm.lane_edges:
        gap = np.linalg.norm(rm.lanes[i].centerline[-1] - rm.lanes[j].centerline[0])
        assert gap < 0.5, (rm.lanes[i].id, rm.lanes[j].id, gap)


@pytest.mark.parametrize("name", ["grid", "crossroad", "straight"])
def test_lanelines_meet_across_connections(maps, name):
    """Where a connection is a lane's only successor or only predecessor, the borders join up."""
    rm = maps[name]
    n_succ = np.bincount([i for i, _ in rm.lane_edges], minlength=len(rm.lanes))
    n_pred = np.bincount([j for _, j in rm.lane_edges], minlength=len(rm.lanes))
    for i, j in rm.lane_edges:
        if n_succ[i] == 1 or n_pred[j] == 1:
            a, b = rm.lanes[i], rm.lanes[j]
            assert np.linalg.norm(a.left_laneline[-1] - b.left_laneline[0]) < 0.05, (a.id, b.id)
            assert np.linalg.norm(a.right_laneline[-1] - b.right_laneline[0]) < 0.05, (a.id, b.id)


@pytest.mark.parametrize("name", ["grid", "crossroad"])
def test_no_sumo_connection_missing(nets, maps, name):
    """Every SUMO connection (lane -> via, or lane -> lane) whose ends meet within 0.1 m is an edge."""
    rm, net = maps[name], read_net(nets[name])
    edges = set(rm.lane_edges)
    checked = 0
    for lane in rm.lanes:
        for conn in net.getLane(lane.id).getOutgoing():
            target = conn.getViaLaneID() or conn.getToLane().getID()
            if target not in rm.lane_index:
                continue
            j = rm.lane_index[target]
            if np.linalg.norm(lane.centerline[-1] - rm.lanes[j].centerline[0]) < 0.1:
                assert (rm.lane_index[lane.id], j) in edges, (lane.id, target)
                checked += 1
    assert checked == len(edges)


def test_split_internal_connection_is_chained(nets, maps):
    """A left turn through an internal junction runs lane -> :C_a -> :C_b -> lane."""
    rm, net = maps["crossroad"], read_net(nets["crossroad"])
    conn = next(c for c in net.getEdge("SC").getLanes()[1].getOutgoing() if c.getTo().getID() == "CW")
    first = conn.getViaLaneID()
    second = next(c for c in net.getLane(first).getOutgoing()).getViaLaneID()
    assert second, "expected SUMO to split the left turn at an internal junction"
    chain = ["SC_1", first, second, "CW_1"]
    for a, b in itertools.pairwise(chain):
        assert (rm.lane_index[a], rm.lane_index[b]) in rm.lane_edges


def test_crossroad_reaches_left_straight_right(maps):
    rm = maps["crossroad"]
    succ: dict[int, set[int]] = {}
    for i, j in rm.lane_edges:
        succ.setdefault(i, set()).add(j)

    def reached_edges(lane_id: str) -> set[str]:
        frontier, out = set(succ[rm.lane_index[lane_id]]), set()
        while frontier:
            k = frontier.pop()
            if rm.lanes[k].is_intersection_or_connector:
                frontier |= succ.get(k, set())
            else:
                out.add(rm.lanes[k].edge_id)
        return out

    south = reached_edges("SC_0") | reached_edges("SC_1")
    assert {"CW", "CN", "CE"} <= south  # left, straight, right from the south approach
    west = reached_edges("WC_0") | reached_edges("WC_1")
    assert "CN" not in west and {"CE", "CS"} <= west  # the deleted left turn stays deleted


def test_degenerate_internal_lane_is_bypassed(nets, maps):
    rm, net = maps["straight"], read_net(nets["straight"])
    assert is_degenerate(net.getLane(":B_0_0"))
    assert not any(lane.is_intersection_or_connector for lane in rm.lanes)
    pairs = {(rm.lanes[i].id, rm.lanes[j].id) for i, j in rm.lane_edges}
    assert pairs == {("AB_0", "BC_0"), ("AB_1", "BC_1")}


def test_bypass_lanes_chain():
    graph = {"a": {"x"}, "x": {"y"}, "y": {"b", "c"}, "b": set(), "c": {"a"}}
    assert bypass_lanes(graph, {"x", "y"}) == {"a": {"b", "c"}, "b": set(), "c": {"a"}}


# ----------------------------------------------------------------------------- areas


def test_crossings_are_closed_polygons(nets, maps):
    net = read_net(nets["grid"])
    crossing_edges = sorted(e.getID() for e in net.getEdges() if e.getFunction() == "crossing")
    crossings = [a for a in maps["grid"].areas if a.category == AreaCategory.PEDESTRIAN_CROSSING]
    assert [a.id for a in crossings] == crossing_edges and crossings
    for area in crossings:
        np.testing.assert_allclose(area.points[0], area.points[-1])
        sumo_lane = net.getEdge(area.id).getLanes()[0]
        assert Polygon(area.points[:, :2]).area == pytest.approx(sumo_lane.getLength() * sumo_lane.getWidth(),
                                                                  rel=0.05)
    assert not any(a.category == AreaCategory.PEDESTRIAN_CROSSING for a in maps["crossroad"].areas)


def test_straight_road_boundary_is_the_road_outline(maps):
    rm = maps["straight"]
    boundaries = [a for a in rm.areas if a.category == AreaCategory.ROAD_BOUNDARY]
    assert boundaries
    y_right = min(lane.right_laneline[:, 1].min() for lane in rm.lanes)
    y_left = max(lane.left_laneline[:, 1].max() for lane in rm.lanes)
    for area in boundaries:
        p = area.points
        on_side = np.isclose(p[:, 1], y_right, atol=0.1) | np.isclose(p[:, 1], y_left, atol=0.1)
        on_end = np.isclose(p[:, 0], 0.0, atol=0.1) | np.isclose(p[:, 0], 200.0, atol=0.1)
        assert np.all(on_side | on_end)
        assert np.sum(np.linalg.norm(np.diff(p, axis=0), axis=1)) <= 50.0 + 1e-6


def test_grid_boundaries_stay_off_the_lanes(maps):
    rm = maps["grid"]
    boundaries = [a for a in rm.areas if a.category == AreaCategory.ROAD_BOUNDARY]
    assert boundaries
    centers = np.vstack([lane.centerline[:, :2] for lane in rm.lanes if not lane.is_intersection_or_connector])
    for area in boundaries:
        d = np.min(np.linalg.norm(area.points[:, None, :2] - centers[None], axis=2), axis=1)
        assert np.all(d > 1.0), area.id  # a curb never runs down a lane's middle


# ----------------------------------------------------------------------------- stop lines and lights


def test_stop_lines_at_signalised_approaches(maps):
    rm = maps["crossroad"]
    assert sorted(s.lane_id for s in rm.stop_lines) == sorted(f"{leg}C_{k}" for leg in "NSEW" for k in (0, 1))
    for stop in rm.stop_lines:
        lane = rm.lanes[rm.lane_index[stop.lane_id]]
        assert np.linalg.norm(stop.points[0] - stop.points[1]) == pytest.approx(lane.width, abs=1e-6)
        np.testing.assert_allclose(stop.points.mean(axis=0), lane.centerline[-1], atol=1e-6)
    assert not maps["straight"].stop_lines
    grid_stop_lanes = {s.lane_id for s in maps["grid"].stop_lines}
    grid_lights = [te for te in maps["grid"].traffic_elements if te.category == TECategory.TRAFFIC_LIGHT]
    assert grid_stop_lanes == {i for te in grid_lights for i in te.lane_ids if ":" not in i}


def test_stop_lines_only_on_the_yielding_approach(maps):
    """At a priority T-junction the minor stem stops; the major road (even its left-turn lane) does not."""
    rm = maps["t_priority"]
    assert sorted(s.lane_id for s in rm.stop_lines) == ["SC_0", "SC_1"]
    assert not [te for te in rm.traffic_elements if te.category == TECategory.TRAFFIC_LIGHT]


@pytest.mark.parametrize("name", ["grid", "crossroad"])
def test_signalised_lanes_link_to_their_light(nets, maps, name):
    rm, net = maps[name], read_net(nets[name])
    lights = [te for te in rm.traffic_elements if te.category == TECategory.TRAFFIC_LIGHT]
    assert lights
    for te in lights:
        assert te.lane_ids and te.link_indices and te.tls_id
        assert set(te.lane_ids) <= set(rm.lane_index)
    for lane in rm.lanes:
        if lane.is_intersection_or_connector:
            continue
        for conn in net.getLane(lane.id).getOutgoing():
            if conn.getTLSID() and conn.getTLLinkIndex() >= 0:
                owners = [te for te in lights if conn.getTLLinkIndex() in te.link_indices
                          and te.tls_id == conn.getTLSID()]
                assert len(owners) == 1 and lane.id in owners[0].lane_ids
                via = conn.getViaLaneID()
                assert via not in rm.lane_index or via in owners[0].lane_ids


def test_light_faces_the_approach_from_the_far_side(maps):
    rm = maps["crossroad"]
    light = next(te for te in rm.traffic_elements if te.id == "tl_C_SC")  # northbound approach
    lane = rm.lanes[rm.lane_index["SC_0"]]
    heading = _direction(lane.centerline, len(lane.centerline) - 2)
    np.testing.assert_allclose(light.normal[:2], -heading, atol=1e-6)
    ahead = (light.center[:2] - lane.centerline[-1, :2]) @ heading
    assert 10.0 <= ahead <= 41.0  # beyond the stop line, across the junction
    assert light.center[2] - lane.centerline[-1, 2] == pytest.approx(5.0)
    assert (light.width, light.height) == (0.4, 1.1)


def _pixels(te: TrafficElement, cam_world: np.ndarray, heading: np.ndarray) -> np.ndarray:
    """Panel corners in a 1600x900 nuScenes-like front camera (fx = 1266) looking along ``heading``."""
    left = np.array([-heading[1], heading[0]])
    rel = te.corners() - cam_world
    forward = rel[:, :2] @ heading
    assert np.all(forward > 0)
    return np.stack([800 - 1266 * (rel[:, :2] @ left) / forward, 450 - 1266 * rel[:, 2] / forward], axis=1)


@pytest.mark.parametrize("name", ["grid", "crossroad"])
def test_front_camera_sees_lights_and_signs(maps, name):
    """A camera 1.5 m up, 3 m before the stop line sees its light; 30 m before, its signs."""
    rm = maps[name]
    for te in rm.traffic_elements:
        lane = rm.lanes[rm.lane_index[next(i for i in te.lane_ids if ":" not in i)]]
        heading = _direction(lane.centerline, len(lane.centerline) - 2)
        setback = 3.0 if te.category == TECategory.TRAFFIC_LIGHT else 30.0
        cam_world = lane.centerline[-1] + np.append(-setback * heading, 1.5)
        uv = _pixels(te, cam_world, heading)
        assert np.all((uv > 0) & (uv < [1600, 900])), (te.id, uv)


def _state(te: TrafficElement, chars: str, length: int = 30) -> str:
    state = ["r"] * length
    for i, ch in zip(te.link_indices, chars, strict=True):
        state[i] = ch
    return "".join(state)


def test_light_attribute_rule():
    te = TrafficElement("tl", TECategory.TRAFFIC_LIGHT, TEAttribute.UNKNOWN, np.zeros(3), [1, 0, 0],
                        0.4, 1.1, ("a",), "J", (2, 3, 4, 5))
    assert light_attribute(te, _state(te, "GGGG")) == TEAttribute.GREEN
    assert light_attribute(te, _state(te, "gggg")) == TEAttribute.GREEN
    assert light_attribute(te, _state(te, "yyyy")) == TEAttribute.YELLOW
    assert light_attribute(te, _state(te, "rrrr")) == TEAttribute.RED
    assert light_attribute(te, _state(te, "uuss")) == TEAttribute.RED
    assert light_attribute(te, _state(te, "OOOO")) == TEAttribute.UNKNOWN
    assert light_attribute(te, _state(te, "oooo")) == TEAttribute.UNKNOWN
    assert light_attribute(te, _state(te, "rGGg")) == TEAttribute.GREEN  # majority (straight) decides
    assert light_attribute(te, _state(te, "rrrG")) == TEAttribute.RED  # protected left only
    assert light_attribute(te, _state(te, "GGrr")) == TEAttribute.RED  # tie: more restrictive
    assert light_attribute(te, _state(te, "yyGG")) == TEAttribute.YELLOW
    assert light_attribute(te, "GGG") == TEAttribute.UNKNOWN  # string too short


def test_light_attribute_on_the_real_program(nets, maps):
    net = sumolib.net.readNet(str(nets["crossroad"]), withPrograms=True)
    phases = [p.state for p in net.getTLS("C").getPrograms()["0"].getPhases()]
    lights = [te for te in maps["crossroad"].traffic_elements if te.category == TECategory.TRAFFIC_LIGHT]
    seen = {light_attribute(te, state) for te in lights for state in phases}
    assert {TEAttribute.GREEN, TEAttribute.YELLOW, TEAttribute.RED} <= seen


# ----------------------------------------------------------------------------- signs


def test_crossroad_signs(maps):
    rm = maps["crossroad"]
    signs = {te.id: te for te in rm.traffic_elements if te.category == TECategory.ROAD_SIGN}
    assert set(signs) == {f"sign_{leg}C_{a}" for leg in "NSE" for a in ("go_straight", "turn_left", "turn_right")} | {
        "sign_WC_go_straight", "sign_WC_turn_right", "sign_WC_no_left_turn"}
    assert signs["sign_SC_turn_right"].lane_ids == ("SC_0",)
    assert signs["sign_SC_turn_left"].lane_ids == ("SC_1",)
    assert signs["sign_WC_no_left_turn"].lane_ids == ("WC_0", "WC_1")
    for te in signs.values():
        lane = rm.lanes[rm.lane_index[te.lane_ids[0]]]
        heading = _direction(lane.centerline, len(lane.centerline) - 2)
        v = te.center[:2] - lane.centerline[-1, :2]
        assert heading[0] * v[1] - heading[1] * v[0] < 0  # right of the approach
        assert v @ heading < 0  # before the stop line
        np.testing.assert_allclose(te.normal[:2], -heading, atol=1e-6)
        assert te.center[2] >= 2.5 and te.width == te.height == 0.8
    assert not [te for te in maps["straight"].traffic_elements]


def test_grid_signs_only_at_intersections(nets, maps):
    """Corners of the grid (two legs) get no signs; T-junctions and the centre do."""
    signs = [te for te in maps["grid"].traffic_elements if te.category == TECategory.ROAD_SIGN]
    approach_edges = {te.id.split("_")[1] for te in signs}
    net = read_net(nets["grid"])
    assert {net.getEdge(e).getToNode().getID() for e in approach_edges} == {"A1", "B0", "B1", "B2", "C1"}


# ----------------------------------------------------------------------------- determinism


def test_extraction_is_deterministic(nets, maps):
    again = extract_roadmap(nets["grid"])
    first = maps["grid"]
    assert [lane.id for lane in again.lanes] == [lane.id for lane in first.lanes]
    assert again.lane_edges == first.lane_edges
    for a, b in zip(again.lanes, first.lanes, strict=True):
        np.testing.assert_array_equal(a.left_laneline, b.left_laneline)
    assert [(a.id, a.points.tobytes()) for a in again.areas] == [(a.id, a.points.tobytes()) for a in first.areas]
    assert [(t.id, t.center.tobytes(), t.lane_ids) for t in again.traffic_elements] == [
        (t.id, t.center.tobytes(), t.lane_ids) for t in first.traffic_elements]
    assert [s.id for s in again.stop_lines] == [s.id for s in first.stop_lines]
    ids = [te.id for te in first.traffic_elements]
    assert ids == sorted(ids) and len(set(ids)) == len(ids)

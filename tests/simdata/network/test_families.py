"""Every road family builds a SUMO network with the expected structure (real SUMO, no mocks)."""

import re
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import sumolib

from simdata.config import (
    FAMILIES,
    Choice,
    CrossroadLayout,
    ForkLayout,
    RampLayout,
    SegmentParams,
    StraightLayout,
    load_scene,
    sample_segment,
)
from simdata.network import NetworkBuildError, build_network
from simdata.network.sumo_tools import run_tool


def make_params(family: str, seed: int = 0, layout=None, **road) -> SegmentParams:
    """Sample ``family`` from the default preset, then pin the given road / layout values."""
    cfg = load_scene("default")
    cfg = replace(cfg, families=Choice((family,), (1.0,)))
    params = sample_segment(cfg, np.random.default_rng(seed))
    params = replace(params, road=replace(params.road, **road))
    return replace(params, layout=layout) if layout is not None else params


def read(path: Path):
    return sumolib.net.readNet(str(path), withInternal=True, withPedestrianConnections=True)


def road_lanes(edge) -> int:
    """Lanes cars may use (sidewalks excluded)."""
    return sum("passenger" in lane.getPermissions() for lane in edge.getLanes())


def normal_edges(net):
    return [e for e in net.getEdges() if e.getFunction() == ""]


def incoming(node):
    return [e for e in node.getIncoming() if e.getFunction() == ""]


def outgoing(node):
    return [e for e in node.getOutgoing() if e.getFunction() == ""]


def longest_route(net) -> float:
    """Length of the longest shortest path from an entry edge to an exit edge, m."""
    edges = [e for e in normal_edges(net) if e.allows("passenger")]
    entries = [e for e in edges if not any(i in edges for i in e.getIncoming())][:12]
    exits = [e for e in edges if not any(o in edges for o in e.getOutgoing())][:12]
    best = 0.0
    for a in entries:
        for b in exits:
            path, _ = net.getShortestPath(a, b, vClass="passenger")
            if path:
                best = max(best, sum(e.getLength() for e in path))
    return best


def crossings(net):
    return [e for e in net.getEdges() if e.getFunction() == "crossing"]


@pytest.fixture(scope="module")
def build(tmp_path_factory):
    root = tmp_path_factory.mktemp("nets")
    count = iter(range(10_000))

    def _build(params: SegmentParams) -> Path:
        return build_network(params, root / f"n{next(count)}")
    return _build


@pytest.mark.parametrize("family", FAMILIES)
def test_family_builds_deterministically(build, family):
    params = make_params(family, seed=5)
    first, second = build(params), build(params)
    data = first.read_bytes()
    assert data == second.read_bytes()
    assert b"generated on" not in data and str(first.parent).encode() not in data
    net = read(first)
    assert normal_edges(net)
    # long enough for a 20-frame drive (~150 m) plus the 51.2 m view in front
    assert longest_route(net) >= 201.2
    for edge in normal_edges(net):
        assert all(lane.getWidth() == pytest.approx(params.road.lane_width, abs=0.01)
                   for lane in edge.getLanes() if "passenger" in lane.getPermissions())


def test_straight_lane_drop_loses_a_lane_and_merges_it(build):
    params = make_params("straight", layout=StraightLayout(lane_drop=True), lanes=2, crosswalks=False)
    net = read(build(params))
    up, down = net.getEdge("AM"), net.getEdge("MB")
    assert road_lanes(up) == 3 and road_lanes(down) == 2
    assert all(lane.getOutgoing() for lane in up.getLanes())  # no dead-end lane: the extra one merges
    targets = [c.getToLane().getID() for lane in up.getLanes() for c in lane.getOutgoing()]
    assert len(targets) > len(set(targets))


def test_straight_grade_gives_3d_shapes(build):
    params = make_params("straight", grade=0.03, lanes=1, crosswalks=False)
    net = read(build(params))
    shape = net.getEdge("AM").getLanes()[0].getShape3D()
    rise = shape[-1][2] - shape[0][2]
    run = shape[-1][0] - shape[0][0]
    assert rise / run == pytest.approx(0.03, abs=1e-3)


def test_curve_turns(build):
    params = make_params("curve", seed=2)
    net = read(build(params))
    shape = np.array(net.getEdge("AM").getLanes()[0].getShape() + net.getEdge("MB").getLanes()[0].getShape())
    heading = np.degrees(np.arctan2(*np.diff(shape, axis=0).T[::-1]))
    assert len(shape) > 10 and np.ptp(heading) >= params.layout.angle - 2.0


def test_t_junction_has_three_arms_and_crossings(build):
    params = make_params("t_junction", junction="priority", crosswalks=True)
    net = read(build(params))
    center = net.getNode("C")
    assert len(incoming(center)) == 3 and center.getType() == "priority"
    assert len(crossings(net)) == 3


@pytest.mark.parametrize("turn_lane", [True, False])
def test_crossroad_is_signalised_with_turns_and_crossings(build, turn_lane):
    layout = CrossroadLayout(turn_lane=turn_lane, turn_lane_length=40.0)
    params = make_params("crossroad", layout=layout, lanes=2, junction="traffic_light", crosswalks=True)
    net = read(build(params))
    center = net.getNode("C")
    approaches = incoming(center)
    assert len(approaches) == 4
    directions = {c.getDirection() for e in approaches for lane in e.getLanes() for c in lane.getOutgoing()}
    assert {"l", "r", "s"} <= directions
    assert len(net.getTrafficLights()) == 1 and center.getType() == "traffic_light"
    assert len(crossings(net)) == 4
    if turn_lane:
        for e in approaches:
            assert road_lanes(e) == 3
            left = e.getLanes()[-1]
            assert {c.getDirection() for c in left.getOutgoing()} == {"l"}


def test_crossroad_without_crosswalks_has_no_crossings(build):
    params = make_params("crossroad", junction="right_before_left", crosswalks=False)
    net = read(build(params))
    assert not crossings(net) and not net.getTrafficLights()
    assert net.getNode("C").getType() == "right_before_left"


def test_grid_guesses_lights_and_crossings(build):
    params = make_params("grid", junction="traffic_light", crosswalks=True, lanes=1)
    net = read(build(params))
    size = params.layout.size
    assert len(net.getTrafficLights()) == size * size
    assert len(crossings(net)) >= 4 * size * size


def test_roundabout_is_marked(build):
    params = make_params("roundabout", seed=3)
    net = read(build(params))
    (ring,) = net.getRoundabouts()
    assert len(ring.getNodes()) == params.layout.arms


def _merging_lanes(net) -> int:
    """Number of (lane) targets reached from two or more incoming lanes."""
    hits = {}
    for edge in normal_edges(net):
        for lane in edge.getLanes():
            for c in lane.getOutgoing():
                hits.setdefault(c.getToLane().getID(), set()).add(lane.getID())
    return sum(len(v) > 1 for v in hits.values())


def _splitting_lanes(net) -> int:
    """Number of lanes that fan out into two or more lanes."""
    return sum(len({c.getToLane().getID() for c in lane.getOutgoing()}) > 1
               for edge in normal_edges(net) for lane in edge.getLanes())


def test_highway_merge_joins_ramp_and_drops_the_acceleration_lane(build):
    params = make_params("highway_merge", lanes=2)
    net = read(build(params))
    merge = net.getNode("M")
    assert len(incoming(merge)) == 2 and len(outgoing(merge)) == 1
    assert road_lanes(net.getEdge("MB")) == 3 and road_lanes(net.getEdge("BC")) == 2
    assert _merging_lanes(net) >= 1


@pytest.mark.parametrize("kind", ["off_ramp", "split"])
def test_fork_splits(build, kind):
    layout = ForkLayout(kind, RampLayout(150.0, 80.0, 15.0))
    net = read(build(make_params("fork", layout=layout, lanes=2)))
    diverge = net.getNode("D")
    assert len(outgoing(diverge)) == 2
    if kind == "off_ramp":
        assert road_lanes(net.getEdge("PD")) == 3 and _splitting_lanes(net) >= 1
    else:
        assert road_lanes(net.getEdge("AD")) == road_lanes(net.getEdge("left")) + road_lanes(net.getEdge("right"))


def test_random_network_is_seeded(build):
    a, b = make_params("random", seed=1), make_params("random", seed=2)
    assert a.seed != b.seed
    assert build(a).read_bytes() != build(b).read_bytes()


def test_tool_failure_names_command_and_stderr(tmp_path):
    with pytest.raises(NetworkBuildError, match=r"(?s)netconvert failed.*command: .*netconvert.*no-such"):
        run_tool("netconvert", ["--node-files", "no-such.nod.xml", "-o", "x.net.xml"], tmp_path)


def test_traffic_light_cycle_follows_params(build):
    params = make_params("crossroad", junction="traffic_light", crosswalks=False)
    params = replace(params, traffic=replace(params.traffic, tls_cycle=75.0))
    text = build(params).read_text()
    logic = text[text.index("<tlLogic"):text.index("</tlLogic>")]
    assert sum(float(d) for d in re.findall(r'duration="([0-9.]+)"', logic)) == pytest.approx(75.0)


@pytest.mark.parametrize("family", FAMILIES)
@pytest.mark.parametrize("seed", [3, 5])
def test_every_lane_continues_unless_its_road_ends(build, family, seed):
    """No car lane dead-ends at a junction: where the edge goes on, each of its lanes connects."""
    net = read(build(make_params(family, seed=seed)))
    for edge in normal_edges(net):
        if edge.getToNode().getType() == "dead_end":
            continue
        for lane in edge.getLanes():
            if "passenger" in lane.getPermissions():
                assert lane.getOutgoing(), f"{family} seed {seed}: lane {lane.getID()} has no connection"

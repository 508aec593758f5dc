"""simdata.roadmap.topology: the lane successor graph on real SUMO networks."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from simdata.roadmap.lanes import is_degenerate
from simdata.roadmap.topology import bypass_lanes


@pytest.mark.parametrize("name", ["grid", "crossroad", "straight", "t_priority", "preset_straight",
                                  "preset_highway_merge", "preset_fork", "preset_roundabout"])
def test_every_edge_is_geometrically_continuous(maps, name):
    rm = maps[name]
    assert rm.lane_edges
    for i, j in rm.lane_edges:
        gap = np.linalg.norm(rm.lanes[i].centerline[-1] - rm.lanes[j].centerline[0])
        assert gap < 0.5, (rm.lanes[i].id, rm.lanes[j].id, gap)


@pytest.mark.parametrize("name", ["grid", "crossroad", "straight", "preset_straight", "preset_highway_merge"])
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
def test_no_sumo_connection_missing(sumo_nets, maps, name):
    """Every SUMO connection (lane -> via, or lane -> lane) whose ends meet within 0.1 m is an edge."""
    rm, net = maps[name], sumo_nets[name]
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


def test_split_internal_connection_is_chained(sumo_nets, maps):
    """A left turn through an internal junction runs lane -> :C_a -> :C_b -> lane."""
    rm, net = maps["crossroad"], sumo_nets["crossroad"]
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


def test_degenerate_internal_lane_is_bypassed(sumo_nets, maps):
    rm, net = maps["straight"], sumo_nets["straight"]
    assert is_degenerate(net.getLane(":B_0_0"))
    assert not any(lane.is_intersection_or_connector for lane in rm.lanes)
    pairs = {(rm.lanes[i].id, rm.lanes[j].id) for i, j in rm.lane_edges}
    assert pairs == {("AB_0", "BC_0"), ("AB_1", "BC_1")}


def test_bypass_lanes_chain():
    graph = {"a": {"x"}, "x": {"y"}, "y": {"b", "c"}, "b": set(), "c": {"a"}}
    assert bypass_lanes(graph, {"x", "y"}) == {"a": {"b", "c"}, "b": set(), "c": {"a"}}

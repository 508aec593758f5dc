"""simdata.roadmap.lanes: lanes, connectors and laneline types on real SUMO networks."""

from __future__ import annotations

import numpy as np
import pytest

from simdata.geometry import polyline_length
from simdata.records import LanelineType
from simdata.roadmap.junctions import is_intersection
from simdata.roadmap.lanes import is_degenerate, is_vehicle_lane


def _direction(points: np.ndarray, k: int) -> np.ndarray:
    d = points[min(k + 1, len(points) - 1), :2] - points[max(min(k, len(points) - 2), 0), :2]
    return d / np.linalg.norm(d)


def _internal(rm):
    return [lane for lane in rm.lanes if lane.id.startswith(":")]


def test_grid_lane_counts_exclude_sidewalks(sumo_nets, maps):
    rm, net = maps["grid"], sumo_nets["grid"]
    normal = [lane for lane in rm.lanes if not lane.id.startswith(":")]
    assert len(normal) == 2 * len(net.getEdges(withInternal=False))  # lane 0 of every edge is a sidewalk
    assert all(not lane.id.endswith("_0") for lane in normal)
    sumo_internal = [sl for e in net.getEdges() if e.getFunction() == "internal" for sl in e.getLanes()
                     if is_vehicle_lane(sl) and not is_degenerate(sl)]
    assert len(_internal(rm)) == len(sumo_internal) > 0
    assert [lane.id for lane in rm.lanes] == sorted(lane.id for lane in rm.lanes)
    # the four corners are bends (two legs): their internal lanes are road, the rest connectors
    corners = {node.getID() for node in net.getNodes() if not is_intersection(node)}
    for lane in _internal(rm):
        at_corner = net.getLane(lane.id).getEdge().getFromNode().getID() in corners
        assert lane.is_intersection_or_connector != at_corner, lane.id
    assert not any(lane.is_intersection_or_connector for lane in normal)


@pytest.mark.parametrize("name", ["crossroad", "grid", "straight", "t_priority", "preset_straight",
                                  "preset_highway_merge", "preset_fork", "preset_crossroad", "preset_grid",
                                  "preset_roundabout"])
def test_connectors_are_the_internal_lanes_of_intersections(sumo_nets, maps, name):
    """Internal lane -> connector iff its junction is an intersection or a roundabout node."""
    rm, net = maps[name], sumo_nets[name]
    ring_nodes = {n for ring in net.getRoundabouts() for n in ring.getNodes()}
    for lane in rm.lanes:
        sumo_lane = net.getLane(lane.id)
        node = sumo_lane.getEdge().getFromNode()
        expected = lane.id.startswith(":") and (is_intersection(node) or node.getID() in ring_nodes)
        assert lane.is_intersection_or_connector == expected, lane.id


@pytest.mark.parametrize("name", ["preset_straight", "preset_highway_merge", "preset_fork"])
def test_no_connectors_on_plain_roads(maps, name):
    """Lane drops, merges and forks are road: their internal lanes exist but are no connectors."""
    rm = maps[name]
    assert _internal(rm)
    assert not any(lane.is_intersection_or_connector for lane in rm.lanes)
    assert all(LanelineType.NONE not in (lane.left_type, lane.right_type) for lane in rm.lanes)


def test_lane_drop_paint_is_carried_through(maps):
    """Straight preset: three lanes drop to two at node M; the internal lanes are painted like a road."""
    rm = maps["preset_straight"]
    drop = sorted((lane for lane in _internal(rm) if lane.id.startswith(":M_2_")), key=lambda lane: lane.id)
    assert [lane.id for lane in drop] == [":M_2_0", ":M_2_1", ":M_2_2"]
    assert [(lane.left_type, lane.right_type) for lane in drop] == [
        (LanelineType.DASH, LanelineType.SOLID), (LanelineType.DASH, LanelineType.DASH),
        (LanelineType.SOLID, LanelineType.DASH)]
    for lane in drop:  # same types as the incoming lane it continues
        incoming = rm.lanes[rm.lane_index[lane.id.replace(":M_2_", "AM_")]]
        assert (lane.left_type, lane.right_type) == (incoming.left_type, incoming.right_type)
        assert 7.0 < polyline_length(lane.centerline) < 10.0  # the 8-9 m internal lanes of the drop


@pytest.mark.parametrize("name", ["preset_straight", "preset_highway_merge", "preset_fork", "preset_crossroad",
                                  "preset_roundabout", "crossroad", "grid"])
def test_laneline_types_follow_the_neighbour_rule(sumo_nets, maps, name):
    """Connectors NONE/NONE; every other lane DASH towards a same-edge vehicle lane, else SOLID."""
    rm, net = maps[name], sumo_nets[name]
    for lane in rm.lanes:
        if lane.is_intersection_or_connector:
            assert (lane.left_type, lane.right_type) == (LanelineType.NONE, LanelineType.NONE), lane.id
            continue
        sumo_lane = net.getLane(lane.id)
        siblings = sumo_lane.getEdge().getLanes()
        k = sumo_lane.getIndex()
        has_left = k + 1 < len(siblings) and is_vehicle_lane(siblings[k + 1])
        has_right = k > 0 and is_vehicle_lane(siblings[k - 1])
        assert lane.left_type == (LanelineType.DASH if has_left else LanelineType.SOLID), lane.id
        assert lane.right_type == (LanelineType.DASH if has_right else LanelineType.SOLID), lane.id


def test_roundabout_ring_lanes_are_connectors(sumo_nets, maps):
    rm, net = maps["preset_roundabout"], sumo_nets["preset_roundabout"]
    ring_nodes = {n for ring in net.getRoundabouts() for n in ring.getNodes()}
    assert ring_nodes
    ring_internal = [lane for lane in _internal(rm) if net.getLane(lane.id).getEdge().getFromNode().getID()
                     in ring_nodes]
    assert ring_internal and all(lane.is_intersection_or_connector for lane in ring_internal)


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


@pytest.mark.parametrize("name", ["grid", "crossroad", "straight", "preset_straight", "preset_fork"])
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


@pytest.mark.parametrize("name", ["grid", "preset_roundabout", "preset_fork"])
def test_centerlines_have_no_repeated_points(maps, name):
    for lane in maps[name].lanes:
        assert np.all(np.linalg.norm(np.diff(lane.centerline[:, :2], axis=0), axis=1) > 1e-6), lane.id

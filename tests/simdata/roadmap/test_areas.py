"""simdata.roadmap.areas: pedestrian crossings and road boundaries on real SUMO networks."""

from __future__ import annotations

import numpy as np
import pytest
from shapely.geometry import LineString, Polygon

from simdata.geometry import polyline_length
from simdata.records import AreaCategory
from simdata.roadmap.areas import BOUNDARY_PIECE_LENGTH, MIN_BOUNDARY_LENGTH, boundary_pieces


def _boundaries(rm):
    return [a for a in rm.areas if a.category == AreaCategory.ROAD_BOUNDARY]


def test_crossings_are_closed_polygons(sumo_nets, maps):
    net = sumo_nets["grid"]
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
    boundaries = _boundaries(rm)
    assert boundaries
    y_right = min(lane.right_laneline[:, 1].min() for lane in rm.lanes)
    y_left = max(lane.left_laneline[:, 1].max() for lane in rm.lanes)
    for area in boundaries:
        p = area.points
        on_side = np.isclose(p[:, 1], y_right, atol=0.1) | np.isclose(p[:, 1], y_left, atol=0.1)
        on_end = np.isclose(p[:, 0], 0.0, atol=0.1) | np.isclose(p[:, 0], 200.0, atol=0.1)
        assert np.all(on_side | on_end)
        assert np.sum(np.linalg.norm(np.diff(p, axis=0), axis=1)) <= 50.0 + 1e-6


def test_boundaries_follow_a_constant_grade(maps):
    """Boundary heights come from the road surface, not from the nearest lane end point."""
    areas = [a for a in maps["straight_graded"].areas if a.category == AreaCategory.ROAD_BOUNDARY]
    assert areas
    for area in areas:
        pts = np.asarray(area.points)
        np.testing.assert_allclose(pts[:, 2], 0.04 * pts[:, 0], atol=0.02)


def test_grid_boundaries_stay_off_the_lanes(maps):
    """Closed grid (no dead ends, whose end caps do cross a centerline): road boundaries run beside lanes."""
    rm = maps["grid"]
    boundaries = _boundaries(rm)
    assert boundaries
    centers = np.vstack([lane.centerline[:, :2] for lane in rm.lanes if not lane.is_intersection_or_connector])
    for area in boundaries:
        d = np.min(np.linalg.norm(area.points[:, None, :2] - centers[None], axis=2), axis=1)
        assert np.all(d > 1.0), area.id  # a road boundary never runs down a lane's middle


def _circle(radius: float) -> np.ndarray:
    """(65, 2) closed ring, counter-clockwise."""
    t = np.linspace(0.0, 2.0 * np.pi, 65)
    return np.column_stack([radius * np.cos(t), radius * np.sin(t)])


def test_boundary_pieces_rule():
    """Rings under 1 m go; a short ring stays whole; a long ring is cut into equal pieces, no sliver."""
    tiny, small, long = _circle(0.1), _circle(0.3), _circle(101.0 / (2 * np.pi))  # 0.63 m, 1.9 m, ~101 m
    assert LineString(tiny).length < MIN_BOUNDARY_LENGTH < LineString(small).length
    pieces = boundary_pieces([tiny, small, long])
    assert len(pieces) == 1 + 3
    np.testing.assert_array_equal(pieces[0], small)
    lengths = [LineString(p).length for p in pieces[1:]]
    np.testing.assert_allclose(lengths, LineString(long).length / 3)
    np.testing.assert_allclose(pieces[1][0], long[0], atol=1e-9)
    np.testing.assert_allclose(pieces[-1][-1], long[-1], atol=1e-9)
    assert max(lengths) <= BOUNDARY_PIECE_LENGTH


@pytest.mark.parametrize("name", ["grid", "crossroad", "preset_straight", "preset_highway_merge", "preset_fork",
                                  "preset_crossroad", "preset_grid", "preset_roundabout"])
def test_no_short_boundary_pieces(maps, name):
    boundaries = _boundaries(maps[name])
    assert boundaries
    assert min(polyline_length(a.points) for a in boundaries) >= MIN_BOUNDARY_LENGTH
    assert [a.id for a in boundaries] == [f"boundary_{k:04d}" for k in range(len(boundaries))]

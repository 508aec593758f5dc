import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from shapely.geometry import LineString, box

from simdata.geometry import (
    Piece,
    clip_polygon_to_rect,
    clip_polyline_to_rect,
    inverse_se3,
    polyline_length,
    resample_polyline,
    rotation_from_yaw_pitch,
    se3,
    slice_polyline,
    transform_points,
)

XR, YR = (-51.2, 51.2), (-25.6, 25.6)


# --------------------------------------------------------------------------- SE(3)


class TestSE3:
    def test_smoke(self):
        t = se3(np.eye(3), np.array([1.0, 2.0, 3.0]))
        assert t.shape == (4, 4)
        np.testing.assert_array_equal(t[:3, 3], [1, 2, 3])

    def test_exception(self):
        with pytest.raises(ValueError, match=r"\(3, 3\)"):
            se3(np.eye(4), np.zeros(3))
        with pytest.raises(ValueError, match=r"\(4, 4\)"):
            inverse_se3(np.eye(3))
        with pytest.raises(ValueError, match=r"\(N, 3\)"):
            transform_points(np.eye(4), np.zeros((5, 2)))

    def test_shape_and_empty(self):
        assert transform_points(np.eye(4), np.zeros((0, 3))).shape == (0, 3)
        assert transform_points(np.eye(4), np.zeros((7, 3))).shape == (7, 3)

    @given(st.floats(-np.pi, np.pi), st.floats(-0.3, 0.3),
           st.lists(st.floats(-1e3, 1e3), min_size=3, max_size=3))
    @settings(max_examples=50, deadline=None)
    def test_round_trip(self, yaw, pitch, t):
        world_SE3_ego = se3(rotation_from_yaw_pitch(yaw, pitch), np.array(t))
        ego_SE3_world = inverse_se3(world_SE3_ego)
        np.testing.assert_allclose(ego_SE3_world @ world_SE3_ego, np.eye(4), atol=1e-9)
        points_ego = np.random.default_rng(0).normal(size=(10, 3)) * 50
        points_world = transform_points(world_SE3_ego, points_ego)
        np.testing.assert_allclose(transform_points(ego_SE3_world, points_world), points_ego, atol=1e-8)

    def test_rotation_conventions(self):
        r = rotation_from_yaw_pitch(np.pi / 2)
        np.testing.assert_allclose(r @ [1, 0, 0], [0, 1, 0], atol=1e-12)  # yaw CCW
        r = rotation_from_yaw_pitch(0.0, 0.1)
        assert (r @ [1, 0, 0])[2] > 0  # positive pitch raises the nose
        np.testing.assert_allclose(np.linalg.det(r), 1.0)


# --------------------------------------------------------------------------- polyline clipping


def _inside(points):
    return (np.all(points[:, 0] >= XR[0]) and np.all(points[:, 0] <= XR[1])
            and np.all(points[:, 1] >= YR[0]) and np.all(points[:, 1] <= YR[1]))


def _on_boundary(p):
    return p[0] in XR or p[1] in YR


class TestClipPolyline:
    def test_smoke_straight_line(self):
        line = np.array([[-100.0, 0.0, 0.0], [100.0, 0.0, 2.0]])
        (piece,) = clip_polyline_to_rect(line, XR, YR)
        assert isinstance(piece, Piece)
        np.testing.assert_array_equal(piece.points[:, 0], [-51.2, 51.2])
        np.testing.assert_allclose(piece.points[:, 2], [1 - 0.512, 1 + 0.512])
        assert not piece.starts_at_start and not piece.ends_at_end

    def test_fully_inside_keeps_flags(self):
        line = np.array([[0.0, 0.0, 0.0], [10.0, 0.0, 0.0], [10.0, 5.0, 0.0]])
        (piece,) = clip_polyline_to_rect(line, XR, YR)
        np.testing.assert_array_equal(piece.points, line)
        assert piece.starts_at_start and piece.ends_at_end
        assert piece.s_range == (0.0, 15.0)

    def test_leave_and_reenter(self):
        u = np.array([[0.0, 0.0, 0.0], [0.0, 40.0, 0.0], [10.0, 40.0, 0.0], [10.0, 0.0, 0.0]])
        pieces = clip_polyline_to_rect(u, XR, YR)
        assert len(pieces) == 2
        a, b = pieces
        assert a.starts_at_start and not a.ends_at_end
        assert not b.starts_at_start and b.ends_at_end
        np.testing.assert_array_equal(a.points[-1], [0.0, 25.6, 0.0])
        np.testing.assert_array_equal(b.points[0], [10.0, 25.6, 0.0])
        assert a.s_range == pytest.approx((0.0, 25.6))
        assert b.s_range == pytest.approx((50 + 14.4, 90.0))

    def test_outside_and_empty(self):
        assert clip_polyline_to_rect(np.array([[100.0, 0, 0], [200.0, 0, 0]]), XR, YR) == []
        assert clip_polyline_to_rect(np.zeros((0, 3)), XR, YR) == []
        assert clip_polyline_to_rect(np.zeros((1, 3)), XR, YR) == []
        # touching a corner from outside gives no piece
        touch = np.array([[60.0, 25.6, 0.0], [51.2, 25.6, 0.0], [51.2, 40.0, 0.0]])
        assert clip_polyline_to_rect(touch, XR, YR) == []

    def test_exception(self):
        with pytest.raises(ValueError, match=r"\(N, 3\)"):
            clip_polyline_to_rect(np.zeros((4, 2)), XR, YR)
        with pytest.raises(ValueError, match="lo < hi"):
            clip_polyline_to_rect(np.zeros((4, 3)), (1, -1), YR)

    @given(st.lists(st.tuples(st.floats(-120, 120), st.floats(-80, 80), st.floats(-5, 5)),
                    min_size=2, max_size=8))
    @settings(max_examples=300, deadline=None)
    def test_exactness(self, vertices):
        points = np.array(vertices, dtype=np.float64)
        pieces = clip_polyline_to_rect(points, XR, YR)
        total = 0.0
        for k, piece in enumerate(pieces):
            assert piece.points.shape[1] == 3 and len(piece.points) >= 2
            assert _inside(piece.points)
            if not piece.starts_at_start:
                assert _on_boundary(piece.points[0])
            else:
                np.testing.assert_array_equal(piece.points[0], points[0])
            if not piece.ends_at_end:
                assert _on_boundary(piece.points[-1])
            else:
                np.testing.assert_array_equal(piece.points[-1], points[-1])
            assert piece.starts_at_start == (k == 0 and piece.starts_at_start)
            s0, s1 = piece.s_range
            assert s1 - s0 == pytest.approx(polyline_length(piece.points), abs=1e-6)
            total += float(LineString(piece.points[:, :2]).length)
        rect = box(XR[0], YR[0], XR[1], YR[1])
        inside = sum(LineString(points[i:i + 2, :2]).intersection(rect).length
                     for i in range(len(points) - 1) if np.any(points[i, :2] != points[i + 1, :2]))
        assert total == pytest.approx(inside, abs=1e-6)

    def test_z_linear(self):
        line = np.array([[0.0, 0.0, 0.0], [0.0, 50.0, 10.0]])
        (piece,) = clip_polyline_to_rect(line, XR, YR)
        assert piece.points[-1, 2] == pytest.approx(10 * 25.6 / 50)


# --------------------------------------------------------------------------- resampling


class TestResample:
    def test_smoke(self):
        out = resample_polyline(np.array([[0.0, 0, 0], [10.0, 0, 0]]), 11)
        np.testing.assert_allclose(out[:, 0], np.arange(11))

    def test_shape(self):
        assert resample_polyline(np.random.default_rng(0).normal(size=(7, 3)), 201).shape == (201, 3)

    def test_exception(self):
        with pytest.raises(ValueError, match="n >= 2"):
            resample_polyline(np.zeros((3, 3)), 1)
        with pytest.raises(ValueError, match=r"\(N, 3\)"):
            resample_polyline(np.zeros((3, 2)), 10)

    def test_empty_and_degenerate(self):
        with pytest.raises(ValueError):
            resample_polyline(np.zeros((0, 3)), 10)
        out = resample_polyline(np.ones((3, 3)), 4)
        np.testing.assert_array_equal(out, np.ones((4, 3)))

    @given(st.lists(st.tuples(st.floats(-50, 50), st.floats(-50, 50), st.floats(-3, 3)),
                    min_size=2, max_size=10), st.integers(2, 50))
    @settings(max_examples=200, deadline=None)
    def test_equal_arc_steps(self, vertices, n):
        points = np.array(vertices)
        if polyline_length(points) < 1e-3:
            return
        out = resample_polyline(points, n)
        np.testing.assert_array_equal(out[0], points[0])
        np.testing.assert_array_equal(out[-1], points[-1])
        # arc-length positions along the original are equally spaced
        s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(points, axis=0), axis=1))])
        length = s[-1]
        assert polyline_length(out) <= length + 1e-9
        if len(points) == 2:
            steps = np.linalg.norm(np.diff(out, axis=0), axis=1)
            np.testing.assert_allclose(steps, length / (n - 1), rtol=1e-6, atol=1e-9)

    def test_slice(self):
        line = np.array([[0.0, 0, 0], [10.0, 0, 0], [10.0, 10, 0]])
        part = slice_polyline(line, 5.0, 15.0)
        np.testing.assert_allclose(part, [[5, 0, 0], [10, 0, 0], [10, 5, 0]])
        with pytest.raises(ValueError):
            slice_polyline(line, 5.0, 1.0)


# --------------------------------------------------------------------------- polygons


class TestClipPolygon:
    def test_smoke_inside(self):
        sq = np.array([[0.0, 0, 1], [4, 0, 1], [4, 3, 1], [0, 3, 1]])
        (ring,) = clip_polygon_to_rect(sq, XR, YR)
        np.testing.assert_array_equal(ring[0], ring[-1])
        assert len(ring) == 5
        np.testing.assert_allclose(ring[:, 2], 1.0)

    def test_clipped_exact(self):
        sq = np.array([[40.0, -5, 0], [60, -5, 2], [60, 5, 2], [40, 5, 0], [40, -5, 0]])
        (ring,) = clip_polygon_to_rect(sq, XR, YR)
        assert ring[:, 0].max() == 51.2
        assert np.all(ring[:, 0] >= 40.0)
        at_edge = ring[ring[:, 0] == 51.2]
        np.testing.assert_allclose(at_edge[:, 2], 2 * 11.2 / 20)

    def test_multiple_pieces(self):
        # a U that pokes out of the top of the range twice
        u = np.array([[0.0, 30, 0], [0, 20, 0], [10, 20, 0], [10, 30, 0], [8, 30, 0],
                      [8, 22, 0], [2, 22, 0], [2, 30, 0]])
        rings = clip_polygon_to_rect(u, XR, (-25.6, 21.0))
        assert len(rings) == 1
        rings = clip_polygon_to_rect(u, XR, (-25.6, 25.6))
        assert len(rings) == 1  # still connected through the bottom bar
        rings = clip_polygon_to_rect(u, XR, (23.0, 40.0))
        assert len(rings) == 2

    def test_outside_empty_exception(self):
        sq = np.array([[100.0, 0, 0], [104, 0, 0], [104, 3, 0]])
        assert clip_polygon_to_rect(sq, XR, YR) == []
        assert clip_polygon_to_rect(np.zeros((0, 3)), XR, YR) == []
        with pytest.raises(ValueError, match="3 distinct"):
            clip_polygon_to_rect(np.zeros((4, 3)), XR, YR)
        with pytest.raises(ValueError, match=r"\(N, 3\)"):
            clip_polygon_to_rect(np.zeros((4, 2)), XR, YR)


def _metres(lo: float, hi: float):
    """Coordinates in metres to the micrometre: shapely's reference returns inf for a segment whose
    squared length underflows (a 1e-278 m segment), which is not a road geometry."""
    return st.floats(lo, hi).map(lambda v: round(v, 6))


@settings(max_examples=50, deadline=None)
@given(st.lists(st.tuples(_metres(-50, 50), _metres(-50, 50)), min_size=1, max_size=6),
       st.lists(st.tuples(_metres(-60, 60), _metres(-60, 60)), min_size=1, max_size=5))
def test_distance_to_polyline_is_shapelys(line, points):
    from shapely.geometry import Point

    from simdata.geometry import distance_to_polyline

    line, points = np.array(line), np.array(points)
    ref = LineString(line) if len(line) > 1 else Point(line[0])
    expected = [ref.distance(Point(p)) for p in points]
    np.testing.assert_allclose(distance_to_polyline(points, line), expected, atol=1e-6)


def test_distance_to_polyline_in_3d_and_bad_shapes():
    from simdata.geometry import distance_to_polyline

    line = np.array([[0.0, 0.0, 0.0], [10.0, 0.0, 0.0]])
    np.testing.assert_allclose(distance_to_polyline(np.array([[5.0, 3.0, 4.0], [-3.0, 0.0, 4.0]]), line), [5.0, 5.0])
    with pytest.raises(ValueError, match=r"\(1, 2\) and \(2, 3\)"):
        distance_to_polyline(np.zeros((1, 2)), line)

"""simdata.network.ground: polylines traced by legs and arcs lie where geometry puts them, and every
node and shape point sits on the graded ground plane."""

import math

import numpy as np
import pytest

from simdata.config import RoadParams
from simdata.network.ground import ARC_STEP, Ground, arc, offset, walk


def test_a_quarter_turn_walks_on_its_circle():
    r = 20.0
    pts = np.array(walk((0.0, 0.0), 0.0, [(10.0, 0.0), (r * math.pi / 2, math.pi / 2)]))
    assert pts[1].tolist() == pytest.approx([10.0, 0.0])  # the straight leg: one point
    turn = pts[1:]
    np.testing.assert_allclose(np.hypot(turn[:, 0] - 10.0, turn[:, 1] - r), r, atol=1e-9)  # centre (10, r)
    np.testing.assert_allclose(turn[-1], [10.0 + r, r], atol=1e-9)
    assert np.linalg.norm(np.diff(turn, axis=0), axis=1).max() <= ARC_STEP + 1e-9


def test_arc_endpoints_and_offset_to_the_right():
    pts = np.array(arc((1.0, 2.0), 5.0, 0.0, math.pi))
    np.testing.assert_allclose(pts[[0, -1]], [[6.0, 2.0], [-4.0, 2.0]], atol=1e-12)
    np.testing.assert_allclose(np.hypot(pts[:, 0] - 1.0, pts[:, 1] - 2.0), 5.0)
    line = [(0.0, 0.0), (5.0, 0.0), (10.0, 0.0)]
    assert offset(line, 1.5) == [(0.0, -1.5), (5.0, 0.0), (10.0, -1.5)]  # heading +x: right is -y


def test_the_ground_is_a_plane_along_x():
    g = Ground(RoadParams(lanes=2, lane_width=3.5, speed=13.9, junction="priority", crosswalks=True, grade=0.04,
                          length=100.0))
    a, b = g.node("a", -50.0, 3.0), g.node("b", 50.0, 3.0)
    assert (a.z, b.z) == pytest.approx((-2.0, 2.0))
    fwd, back = g.two_way("ab", "ba", a, b, [(-50.0, 3.0), (0.0, 8.0), (50.0, 3.0)])
    assert [p[2] for p in fwd.shape] == pytest.approx([-2.0, 0.0, 2.0])
    assert back.shape == tuple(reversed(fwd.shape)) and (back.src, back.dst) == ("b", "a")
    assert fwd.lanes == 2 and g.sidewalk > 0
    assert Ground(RoadParams(1, 3.0, 10.0, "priority", False, 0.0, 50.0)).sidewalk == 0.0

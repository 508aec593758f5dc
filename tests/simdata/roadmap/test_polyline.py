"""simdata.roadmap.polyline shares the generic helpers of simdata.geometry (one of each)."""

from __future__ import annotations

import numpy as np

import simdata.geometry
import simdata.roadmap.polyline
from simdata.geometry import dedupe_polyline


def test_polyline_length_is_the_geometry_one():
    assert simdata.roadmap.polyline.polyline_length is simdata.geometry.polyline_length
    assert not hasattr(simdata.roadmap.polyline, "clean_polyline")


def test_dedupe_polyline_modes():
    points = np.array([[0, 0, 0], [0, 0, 0], [0, 0, 1], [1e-9, 0, 1], [1, 0, 1], [2, 0, 1]], dtype=float)
    np.testing.assert_array_equal(dedupe_polyline(points), points[[0, 2, 3, 4, 5]])  # exact 3-D repeats
    np.testing.assert_array_equal(dedupe_polyline(points, tol=1e-6, xy_only=True), points[[0, 4, 5]])
    np.testing.assert_array_equal(dedupe_polyline(points[:1]), points[:1])

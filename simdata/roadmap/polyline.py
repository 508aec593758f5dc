"""Polyline geometry in the world frame (x east, y north, z up): border offsets and tangents.

Generic polyline helpers (length, de-duplication, clipping, resampling) are in
:mod:`simdata.geometry`. Every function takes and returns ``(N, 3)`` float arrays; x/y
are treated in the plane and z is carried along unchanged.
"""

from __future__ import annotations

import numpy as np

from simdata.geometry import polyline_length

__all__ = [  # polyline_length lives in simdata.geometry; re-exported for callers of this module
    "end_direction", "end_normal", "mitre_normals", "offset_polyline", "point_before_end",
    "polyline_length", "start_direction", "start_normal",
]

_MAX_MITER = 3.0  # cap on 1/cos(half turn angle) so sharp kinks do not spike


def _segment_left_normals(points_world: np.ndarray) -> np.ndarray:
    """(N-1, 2) unit normals pointing to the left of each segment (rotate +90 deg)."""
    d = np.diff(points_world[:, :2], axis=0)
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    return np.stack([-d[:, 1], d[:, 0]], axis=1)


def start_normal(points_world: np.ndarray) -> np.ndarray:
    """(2,) unit left normal of the first segment."""
    return _segment_left_normals(points_world[:2])[0]


def end_normal(points_world: np.ndarray) -> np.ndarray:
    """(2,) unit left normal of the last segment."""
    return _segment_left_normals(points_world[-2:])[0]


def mitre_normals(normals_a: np.ndarray, normals_b: np.ndarray) -> np.ndarray:
    """(K, 2) vertex offsets joining segments with unit left normals ``a`` then ``b``.

    The bisector, scaled so both segments end up exactly one unit away (capped at
    ``_MAX_MITER`` for very sharp kinks).
    """
    normals_a, normals_b = np.atleast_2d(normals_a), np.atleast_2d(normals_b)
    bisector = normals_a + normals_b
    norm = np.linalg.norm(bisector, axis=1, keepdims=True)
    bisector = np.where(norm > 1e-9, bisector / np.maximum(norm, 1e-12), normals_a)
    cos_half = np.sum(bisector * normals_a, axis=1, keepdims=True)
    return bisector * np.minimum(1.0 / np.maximum(cos_half, 1e-9), _MAX_MITER)


def offset_polyline(points_world: np.ndarray, offset: float, first_normal: np.ndarray | None = None,
                    last_normal: np.ndarray | None = None) -> np.ndarray:
    """Offset a polyline sideways by ``offset`` metres (positive = left of the driving direction).

    Mitre offset with one output point per input point (see ``mitre_normals``). The end
    points move along ``first_normal`` / ``last_normal`` when given (so a lane's borders
    can meet its neighbour's borders exactly), else along their segment's normal. z is kept.
    """
    normals = _segment_left_normals(points_world)
    vertex_normals = np.empty((len(points_world), 2))
    vertex_normals[0] = normals[0] if first_normal is None else first_normal
    vertex_normals[-1] = normals[-1] if last_normal is None else last_normal
    if len(points_world) > 2:
        vertex_normals[1:-1] = mitre_normals(normals[:-1], normals[1:])
    out = points_world.copy()
    out[:, :2] += offset * vertex_normals
    return out


def end_direction(points_world: np.ndarray) -> np.ndarray:
    """(3,) horizontal unit tangent at the last point."""
    return _horizontal_unit(points_world[-1] - points_world[-2])


def start_direction(points_world: np.ndarray) -> np.ndarray:
    """(3,) horizontal unit tangent at the first point."""
    return _horizontal_unit(points_world[1] - points_world[0])


def _horizontal_unit(v: np.ndarray) -> np.ndarray:
    h = np.array([v[0], v[1], 0.0])
    return h / np.linalg.norm(h)


def point_before_end(points_world: np.ndarray, distance: float) -> tuple[np.ndarray, np.ndarray]:
    """The point ``distance`` metres (arc length, x/y) before the end, and the unit tangent there.

    ``distance`` is clamped to the polyline length.
    """
    seg = np.diff(points_world, axis=0)
    seg_len = np.linalg.norm(seg[:, :2], axis=1)
    remaining = min(max(distance, 0.0), float(seg_len.sum()))
    for k in range(len(seg) - 1, -1, -1):
        if remaining <= seg_len[k] or k == 0:
            t = 1.0 - min(remaining / seg_len[k], 1.0)
            return points_world[k] + t * seg[k], _horizontal_unit(seg[k])
        remaining -= seg_len[k]
    raise AssertionError("unreachable")

"""Polyline geometry in the world frame (x east, y north, z up).

Every function takes and returns ``(N, 3)`` float arrays; x/y are treated in the
plane and z is carried along unchanged.
"""

from __future__ import annotations

import numpy as np

_MAX_MITER = 3.0  # cap on 1/cos(half turn angle) so sharp kinks do not spike


def clean_polyline(points_world) -> np.ndarray:
    """Drop consecutive points that coincide in x/y (SUMO shapes sometimes repeat a point)."""
    pts = np.asarray(points_world, dtype=np.float64).reshape(-1, 3)
    if len(pts) < 2:
        return pts
    step = np.linalg.norm(np.diff(pts[:, :2], axis=0), axis=1)
    keep = np.concatenate([[True], step > 1e-6])
    return pts[keep]


def polyline_length(points_world: np.ndarray) -> float:
    """3-D arc length of a polyline."""
    if len(points_world) < 2:
        return 0.0
    return float(np.linalg.norm(np.diff(points_world, axis=0), axis=1).sum())


def _segment_left_normals(points_world: np.ndarray) -> np.ndarray:
    """(N-1, 2) unit normals pointing to the left of each segment (rotate +90 deg)."""
    d = np.diff(points_world[:, :2], axis=0)
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    return np.stack([-d[:, 1], d[:, 0]], axis=1)


def offset_polyline(points_world: np.ndarray, offset: float) -> np.ndarray:
    """Offset a polyline sideways by ``offset`` metres (positive = left of the driving direction).

    Mitre offset with one output point per input point: the vertex moves along the
    bisector of the adjacent segment normals, scaled so both adjacent segments end up
    exactly ``offset`` away (capped at ``_MAX_MITER`` for very sharp kinks). z is kept.
    """
    normals = _segment_left_normals(points_world)
    vertex_normals = np.empty((len(points_world), 2))
    vertex_normals[0] = normals[0]
    vertex_normals[-1] = normals[-1]
    if len(points_world) > 2:
        bisector = normals[:-1] + normals[1:]
        norm = np.linalg.norm(bisector, axis=1, keepdims=True)
        bisector = np.where(norm > 1e-9, bisector / np.maximum(norm, 1e-12), normals[:-1])
        cos_half = np.sum(bisector * normals[:-1], axis=1, keepdims=True)
        scale = np.minimum(1.0 / np.maximum(cos_half, 1e-9), _MAX_MITER)
        vertex_normals[1:-1] = bisector * scale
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

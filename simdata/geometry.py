"""Pure-numpy geometry: rigid transforms, polyline/polygon clipping and resampling.

Transforms are named by the frames they connect: ``a_SE3_b`` maps points expressed in
frame ``b`` to frame ``a`` (``points_a = a_SE3_b @ points_b``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import shapely
from shapely.geometry import Polygon, box

_EPS_LENGTH = 1e-6


def _check_points(name: str, points: np.ndarray, dim: int = 3) -> np.ndarray:
    arr = np.asarray(points, dtype=np.float64)
    if arr.ndim != 2 or arr.shape[1] != dim:
        raise ValueError(f"{name}: expected shape (N, {dim}), got {arr.shape}")
    return arr


def _check_range(name: str, value) -> tuple[float, float]:
    lo, hi = (float(v) for v in value)
    if not lo < hi:
        raise ValueError(f"{name}: expected (lo, hi) with lo < hi, got {value}")
    return lo, hi


# --------------------------------------------------------------------------- SE(3)


def se3(rotation: np.ndarray, translation: np.ndarray) -> np.ndarray:
    """Build a homogeneous rigid transform.

    Args:
        rotation: rotation matrix.
        translation: translation vector.

    Returns:
        the homogeneous matrix ``[[R, t], [0, 1]]``.

    Shape:
        - rotation: :math:`(3, 3)`
        - translation: :math:`(3,)`
        - output: :math:`(4, 4)`
    """
    rotation = np.asarray(rotation, dtype=np.float64)
    translation = np.asarray(translation, dtype=np.float64)
    if rotation.shape != (3, 3) or translation.shape != (3,):
        raise ValueError(f"se3: expected rotation (3, 3) and translation (3,), got "
                         f"{rotation.shape} and {translation.shape}")
    out = np.eye(4)
    out[:3, :3] = rotation
    out[:3, 3] = translation
    return out


def inverse_se3(a_SE3_b: np.ndarray) -> np.ndarray:
    """Invert a rigid transform exactly (``R^T``, ``-R^T t``).

    Args:
        a_SE3_b: transform from frame b to frame a.

    Returns:
        ``b_SE3_a``.

    Shape:
        - a_SE3_b: :math:`(4, 4)`
        - output: :math:`(4, 4)`
    """
    a_SE3_b = np.asarray(a_SE3_b, dtype=np.float64)
    if a_SE3_b.shape != (4, 4):
        raise ValueError(f"inverse_se3: expected (4, 4), got {a_SE3_b.shape}")
    rot_t = a_SE3_b[:3, :3].T
    return se3(rot_t, -rot_t @ a_SE3_b[:3, 3])


def transform_points(a_SE3_b: np.ndarray, points_b: np.ndarray) -> np.ndarray:
    """Map points from frame b to frame a.

    Args:
        a_SE3_b: transform from frame b to frame a.
        points_b: points expressed in frame b.

    Returns:
        ``points_a``.

    Shape:
        - a_SE3_b: :math:`(4, 4)`
        - points_b: :math:`(N, 3)`
        - output: :math:`(N, 3)`
    """
    a_SE3_b = np.asarray(a_SE3_b, dtype=np.float64)
    if a_SE3_b.shape != (4, 4):
        raise ValueError(f"transform_points: expected a_SE3_b (4, 4), got {a_SE3_b.shape}")
    points_b = _check_points("transform_points: points_b", points_b)
    return points_b @ a_SE3_b[:3, :3].T + a_SE3_b[:3, 3]


def rotation_from_yaw_pitch(yaw: float, pitch: float = 0.0) -> np.ndarray:
    """Rotation of a body frame (x forward, y left, z up) with heading ``yaw`` and ``pitch``.

    ``R = Rz(yaw) @ Ry(-pitch)``: yaw is counter-clockwise about +z from +x; a positive
    pitch raises the nose (x axis tilts towards +z).

    Args:
        yaw: heading, radians.
        pitch: nose-up angle, radians.

    Returns:
        ``world_R_body``.

    Shape:
        - output: :math:`(3, 3)`
    """
    cy, sy = np.cos(yaw), np.sin(yaw)
    cp, sp = np.cos(pitch), np.sin(pitch)
    rz = np.array([[cy, -sy, 0.0], [sy, cy, 0.0], [0.0, 0.0, 1.0]])
    ry = np.array([[cp, 0.0, -sp], [0.0, 1.0, 0.0], [sp, 0.0, cp]])
    return rz @ ry


# --------------------------------------------------------------------------- polylines


def polyline_length(points: np.ndarray) -> float:
    """Total 3-D arc length.

    Args:
        points: polyline vertices.

    Returns:
        the length, metres.

    Shape:
        - points: :math:`(N, 3)`
    """
    points = _check_points("polyline_length: points", points)
    if len(points) < 2:
        return 0.0
    return float(np.linalg.norm(np.diff(points, axis=0), axis=1).sum())


@dataclass(frozen=True)
class Piece:
    """One part of a polyline that lies inside a clipping rectangle.

    Attributes:
        points: (M, 3) vertices, M >= 2, in the original direction.
        starts_at_start: the piece begins at the original polyline's first point.
        ends_at_end: the piece ends at the original polyline's last point.
        s_range: arc-length positions (3-D, metres) of the piece's ends along the original.
    """

    points: np.ndarray
    starts_at_start: bool
    ends_at_end: bool
    s_range: tuple[float, float]


def _liang_barsky(p0, p1, x_range, y_range):
    """Visible parameter interval of segment p0->p1 and the boundary that fixes each end.

    Returns ``None`` or ``(t0, t1, edge0, edge1)``; an edge is ``(axis, value)`` or ``None``.
    """
    d = p1[:2] - p0[:2]
    t0, t1, edge0, edge1 = 0.0, 1.0, None, None
    for axis, (lo, hi) in enumerate((x_range, y_range)):
        for p, q, value in ((-d[axis], p0[axis] - lo, lo), (d[axis], hi - p0[axis], hi)):
            if p == 0.0:  # parallel to this boundary
                if q < 0.0:
                    return None
                continue
            with np.errstate(over="ignore"):
                r = q / p  # +-inf for a tiny p is handled correctly below
            if p < 0.0:
                if r > t0:
                    t0, edge0 = r, (axis, value)
            elif r < t1:
                t1, edge1 = r, (axis, value)
    if t0 > t1:
        return None
    return t0, t1, edge0, edge1


def _point_at(p0, p1, t, edge):
    point = p0 + t * (p1 - p0) if t > 0.0 else p0.copy()
    if edge is not None:
        point[edge[0]] = edge[1]  # land exactly on the boundary
    return point


def dedupe_polyline(points: np.ndarray, tol: float = 0.0, xy_only: bool = False) -> np.ndarray:
    """Drop each point that repeats the point before it.

    A point is dropped when its step from its predecessor (in the input) is at most ``tol``
    metres: with ``tol = 0`` only exact repeats go. ``xy_only`` measures the step in x/y
    alone, so a point straight above its predecessor goes too (the planar normals of a
    polyline need non-zero x/y steps). The first point is always kept.

    Args:
        points: polyline vertices.
        tol: largest step, metres, that counts as a repeat.
        xy_only: measure steps in x/y only.

    Returns:
        the remaining vertices, in order.

    Shape:
        - points: :math:`(N, 3)`
        - output: :math:`(M, 3)`, :math:`M \\le N`
    """
    points = _check_points("dedupe_polyline: points", points)
    if len(points) < 2:
        return points
    step = np.diff(points[:, :2] if xy_only else points, axis=0)
    keep = np.ones(len(points), dtype=bool)
    keep[1:] = np.linalg.norm(step, axis=1) > tol if tol > 0.0 else np.any(step != 0.0, axis=1)
    return points[keep]


def clip_polyline_to_rect(points: np.ndarray, x_range, y_range) -> list[Piece]:
    """Clip a polyline to an axis-aligned rectangle in x-y (Liang–Barsky per segment).

    Cuts land exactly on the boundary; z is interpolated linearly along the cut segment.
    A polyline that leaves and re-enters the rectangle gives several pieces, in order.
    Pieces shorter than 1e-6 m or with fewer than 2 distinct points are dropped.

    Args:
        points: polyline vertices.
        x_range: ``(x_min, x_max)``.
        y_range: ``(y_min, y_max)``.

    Returns:
        the pieces inside the closed rectangle, in polyline order.

    Shape:
        - points: :math:`(N, 3)`
        - each piece's points: :math:`(M, 3)`, :math:`M \\ge 2`
    """
    points = _check_points("clip_polyline_to_rect: points", points)
    x_range = _check_range("clip_polyline_to_rect: x_range", x_range)
    y_range = _check_range("clip_polyline_to_rect: y_range", y_range)
    n_seg = len(points) - 1
    if n_seg < 1:
        return []
    x, y = points[:, 0], points[:, 1]
    if x.max() < x_range[0] or x.min() > x_range[1] or y.max() < y_range[0] or y.min() > y_range[1]:
        return []  # wholly outside one side: no segment can reach the rectangle
    seg_len = np.linalg.norm(np.diff(points, axis=0), axis=1)
    s_vertex = np.concatenate([[0.0], np.cumsum(seg_len)])

    inside = (x.min() >= x_range[0]) & (x.max() <= x_range[1]) & (y.min() >= y_range[0]) & (y.max() <= y_range[1])
    if inside:
        arr = dedupe_polyline(points)
        if len(arr) < 2 or s_vertex[-1] < _EPS_LENGTH:
            return []
        return [Piece(arr, True, True, (0.0, float(s_vertex[-1])))]

    pieces: list[Piece] = []
    current: list[np.ndarray] = []
    meta: dict = {}

    def close():
        if current:
            arr = dedupe_polyline(np.array(current))
            if len(arr) >= 2 and polyline_length(arr) >= _EPS_LENGTH:
                pieces.append(Piece(arr, meta["start"], meta["end"], (float(meta["s0"]), float(meta["s1"]))))
        current.clear()

    connected = False  # the previous segment's visible part reached its end point
    for i in range(n_seg):
        p0, p1 = points[i], points[i + 1]
        hit = _liang_barsky(p0, p1, x_range, y_range)
        if hit is None:
            close()
            connected = False
            continue
        t0, t1, edge0, edge1 = hit
        if not (connected and t0 == 0.0):
            close()
            current.append(_point_at(p0, p1, t0, edge0))
            meta.update(start=(i == 0 and t0 == 0.0), s0=s_vertex[i] + t0 * seg_len[i])
        current.append(_point_at(p0, p1, t1, edge1) if t1 < 1.0 else p1.copy())
        meta.update(end=(i == n_seg - 1 and t1 == 1.0), s1=s_vertex[i] + t1 * seg_len[i])
        connected = t1 == 1.0
        if not connected:
            close()
    close()
    return pieces


def resample_polyline(points: np.ndarray, n: int) -> np.ndarray:
    """Resample a polyline to ``n`` points equally spaced in 3-D arc length.

    The first and last points are kept exactly. A zero-length polyline gives ``n`` copies
    of its first point.

    Args:
        points: polyline vertices, at least one.
        n: number of output points, at least 2.

    Returns:
        the resampled polyline.

    Shape:
        - points: :math:`(N, 3)`
        - output: :math:`(n, 3)`
    """
    points = _check_points("resample_polyline: points", points)
    if len(points) < 1 or n < 2:
        raise ValueError(f"resample_polyline: expected points (N>=1, 3) and n >= 2, got "
                         f"{points.shape} and n={n}")
    points = dedupe_polyline(points)
    if len(points) == 1:
        return np.repeat(points, n, axis=0)
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(points, axis=0), axis=1))])
    targets = np.linspace(0.0, s[-1], n)
    out = np.stack([np.interp(targets, s, points[:, k]) for k in range(3)], axis=1)
    out[0], out[-1] = points[0], points[-1]
    return out


def densify_polyline(points: np.ndarray, step: float = 1.0) -> np.ndarray:
    """`resample_polyline` to points at most ``step`` metres apart (3-D arc length), ends kept.

    Shape:
        - points: :math:`(N, 3)`
        - output: :math:`(M, 3)`, ``M = max(2, ceil(length / step) + 1)``
    """
    points = _check_points("densify_polyline: points", points)
    length = float(np.linalg.norm(np.diff(points, axis=0), axis=1).sum())
    return resample_polyline(points, max(2, math.ceil(length / step) + 1))


def slice_polyline(points: np.ndarray, s_start: float, s_end: float) -> np.ndarray:
    """The part of a polyline between two arc-length positions.

    Args:
        points: polyline vertices.
        s_start: start position, metres from the first point (clamped to the polyline).
        s_end: end position, metres, ``>= s_start`` (clamped).

    Returns:
        the sub-polyline, with interpolated end points.

    Shape:
        - points: :math:`(N, 3)`, :math:`N \\ge 2`
        - output: :math:`(M, 3)`, :math:`M \\ge 2`
    """
    points = _check_points("slice_polyline: points", points)
    if len(points) < 2 or s_end < s_start:
        raise ValueError(f"slice_polyline: expected points (N>=2, 3) and s_start <= s_end, got "
                         f"{points.shape}, {s_start}, {s_end}")
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(points, axis=0), axis=1))])
    s_start, s_end = np.clip([s_start, s_end], 0.0, s[-1])

    def at(t):
        return np.array([np.interp(t, s, points[:, k]) for k in range(3)])

    inner = points[(s > s_start) & (s < s_end)]
    return np.vstack([at(s_start), inner, at(s_end)])


# --------------------------------------------------------------------------- polygons


def distance_to_polyline(points: np.ndarray, line: np.ndarray) -> np.ndarray:
    """Distance of each point to the polyline ``line`` (to the nearest point of its segments).

    Args:
        points: the points, in 2-D or 3-D.
        line: the polyline, in the points' dimension; one point: the distance to it.

    Returns:
        The distances.

    Shape:
        - points: :math:`(N, D)`, line: :math:`(M, D)` with M >= 1 -> :math:`(N,)`

    Raises:
        ValueError: the shapes do not match (shown).
    """
    points, line = np.asarray(points, dtype=np.float64), np.asarray(line, dtype=np.float64)
    if points.ndim != 2 or line.ndim != 2 or points.shape[1] != line.shape[1] or len(line) == 0:
        raise ValueError(f"points (N, D) and line (M >= 1, D) expected, got {points.shape} and {line.shape}")
    if len(line) == 1:
        return np.linalg.norm(points - line[0], axis=1)
    a, ab = line[:-1], np.diff(line, axis=0)
    t = np.einsum("nmk,mk->nm", points[:, None] - a[None], ab) / np.maximum(np.einsum("mk,mk->m", ab, ab), 1e-12)
    closest = a[None] + np.clip(t, 0.0, 1.0)[..., None] * ab[None]
    return np.linalg.norm(points[:, None] - closest, axis=2).min(axis=1)


def _z_from_ring(xy: np.ndarray, ring: np.ndarray) -> np.ndarray:
    """z for each 2-D point, interpolated on the nearest segment of the 3-D ring."""
    a, b = ring[:-1], ring[1:]
    ab = b[:, :2] - a[:, :2]
    denom = np.maximum((ab * ab).sum(axis=1), 1e-18)
    t = np.clip(((xy[:, None, :] - a[None, :, :2]) * ab[None]).sum(axis=2) / denom, 0.0, 1.0)
    foot = a[None, :, :2] + t[..., None] * ab[None]
    nearest = np.argmin(((xy[:, None, :] - foot) ** 2).sum(axis=2), axis=1)
    tn = t[np.arange(len(xy)), nearest]
    return a[nearest, 2] + tn * (b[nearest, 2] - a[nearest, 2])


def clip_polygon_to_rect(ring: np.ndarray, x_range, y_range) -> list[np.ndarray]:
    """Clip a polygon to an axis-aligned rectangle in x-y.

    The clipping is exact in 2-D (shapely). Each output vertex takes z by linear
    interpolation along the nearest edge of the input ring. Each result is a closed ring
    (last point repeats the first); a concave polygon may give several.

    Args:
        ring: polygon vertices, closed or not, at least 3 distinct.
        x_range: ``(x_min, x_max)``.
        y_range: ``(y_min, y_max)``.

    Returns:
        the clipped closed rings (empty list when nothing is inside).

    Shape:
        - ring: :math:`(N, 3)`
        - each output: :math:`(M, 3)`, closed
    """
    ring = _check_points("clip_polygon_to_rect: ring", ring)
    x_range = _check_range("clip_polygon_to_rect: x_range", x_range)
    y_range = _check_range("clip_polygon_to_rect: y_range", y_range)
    if len(ring) == 0:
        return []
    closed = ring if np.array_equal(ring[0], ring[-1]) else np.vstack([ring, ring[:1]])
    if len(dedupe_polyline(closed)) < 4:
        raise ValueError(f"clip_polygon_to_rect: need at least 3 distinct vertices, got {ring.shape}")
    poly = Polygon(closed[:, :2])
    if not poly.is_valid:
        poly = shapely.make_valid(poly)
    clipped = poly.intersection(box(x_range[0], y_range[0], x_range[1], y_range[1]))
    out = []
    for geom in getattr(clipped, "geoms", [clipped]):
        if geom.geom_type == "Polygon" and not geom.is_empty and geom.area > 0.0:
            xy = np.asarray(geom.exterior.coords, dtype=np.float64)
            out.append(np.column_stack([xy, _z_from_ring(xy, closed)]))
        elif geom.geom_type == "MultiPolygon":
            for sub in geom.geoms:
                xy = np.asarray(sub.exterior.coords, dtype=np.float64)
                out.append(np.column_stack([xy, _z_from_ring(xy, closed)]))
    return out

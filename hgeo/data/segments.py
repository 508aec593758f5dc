"""Lane segments of a ``-ls.json`` annotation as model targets, and pedestrian crossings both ways.

The devkit's lane-segment task scores lane segments (``lane_segment``: centerline, left and right
laneline, 10 points each) and pedestrian crossings (``area`` of category 1: a closed ring of 20
points). Like LaneSegNet, the model predicts a pedestrian crossing as a lane segment of category 1:
``crossing_segment`` turns a ring into one (its minimum rotated rectangle; the two long sides are the
boundaries, directed so that the heading lies in [-45, 135) degrees, left on the left), and
``crossing_area`` turns a predicted one back into the submission's ring (left boundary, right boundary
reversed, closed, resampled by arc length to 20 points, first point repeated last), so that a perfect
crossing segment scores a near-zero Chamfer distance against its ring.
"""

from __future__ import annotations

import numpy as np
from shapely.geometry import MultiPoint

POINTS = 10  # points of every lane-segment curve
RING_POINTS = 20  # points of an area ring
CROSSING = 1  # area category of a pedestrian crossing


def resample(line: np.ndarray, n: int) -> np.ndarray:
    """``n`` points at equal arc length along the polyline ``line``.

    Shape:
        - line: :math:`(m, d)`, m >= 1; output :math:`(n, d)`.
    """
    line = np.asarray(line, np.float64)
    if line.ndim != 2 or len(line) < 1:
        raise ValueError(f"line must be (m, d) with m >= 1, got {line.shape}")
    seg = np.linalg.norm(np.diff(line[:, :2], axis=0), axis=1)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    if s[-1] <= 0:
        return np.repeat(line[:1], n, axis=0)
    t = np.linspace(0.0, s[-1], n)
    return np.stack([np.interp(t, s, line[:, k]) for k in range(line.shape[1])], -1)


def crossing_segment(ring: np.ndarray) -> np.ndarray:
    """A pedestrian-crossing ring as a lane segment (module docstring).

    Args:
        ring: the area's points, metres (ego); closed or not.

    Returns:
        (centerline, left, right) stacked, each ``POINTS`` points; heights from the nearest ring point.

    Shape:
        - ring: :math:`(m, 3)`, m >= 3; output :math:`(3, 10, 3)` float32.
    """
    ring = np.asarray(ring, np.float64)
    if ring.ndim != 2 or ring.shape[1] != 3 or len(ring) < 3:
        raise ValueError(f"ring must be (m, 3) with m >= 3, got {ring.shape}")
    rect = MultiPoint([tuple(p) for p in ring[:, :2]]).minimum_rotated_rectangle
    corners = np.asarray(rect.exterior.coords)[:4] if rect.geom_type == "Polygon" else None
    if corners is None or len(corners) < 4:  # degenerate (collinear) ring: its extent as both boundaries
        ends = ring[[np.argmin(ring[:, 0]), np.argmax(ring[:, 0])], :2]
        corners = np.stack([ends[0], ends[1], ends[1], ends[0]])
    a, b, c, d = corners
    if np.linalg.norm(b - a) < np.linalg.norm(c - b):
        a, b, c, d = b, c, d, a  # the long sides first: a -> b and d -> c
    one, two = np.stack([a, b]), np.stack([d, c])
    heading = np.degrees(np.arctan2(*(one[1] - one[0])[::-1]))
    if heading < -45 or heading >= 135:
        one, two = one[::-1], two[::-1]
    direction = one[1] - one[0]
    offset = two.mean(0) - one.mean(0)
    left, right = (two, one) if direction[0] * offset[1] - direction[1] * offset[0] > 0 else (one, two)
    lines = []
    for line in (left, right):
        xy = resample(line, POINTS)
        near = np.argmin(np.linalg.norm(ring[None, :, :2] - xy[:, None], axis=-1), axis=1)
        lines.append(np.concatenate([xy, ring[near, 2:3]], -1))
    left, right = lines
    return np.stack([(left + right) / 2, left, right]).astype(np.float32)


def crossing_area(left: np.ndarray, right: np.ndarray) -> np.ndarray:
    """The ring of a pedestrian crossing predicted as a lane segment: (m, 3), (m, 3) -> (20, 3) float32."""
    loop = np.concatenate([np.asarray(left), np.asarray(right)[::-1], np.asarray(left)[:1]])
    return resample(loop, RING_POINTS).astype(np.float32)


def segment_targets(ann: dict, max_segments: int) -> dict[str, np.ndarray]:
    """Model targets of one ``-ls.json`` annotation: its lane segments, then its pedestrian crossings.

    Args:
        ann: the frame's ``annotation`` (``lane_segment``, ``area``, ``topology_lsls``).
        max_segments: keep at most this many (lane segments first).

    Returns:
        ``segments (n, 3, 10, 3)`` float32 (centerline, left, right), ``segment_labels`` (0 lane
        segment, 1 pedestrian crossing), ``left_types``, ``right_types`` (n,) int64 and
        ``topology_lsls (n, n)`` float32 (the crossings have no edges).

    Raises:
        ValueError: a curve that is not (10, 3), or a topology of the wrong shape.
    """
    segs = ann.get("lane_segment") or []
    rows = []
    for i, s in enumerate(segs):
        curves = [np.asarray(s[k], np.float32) for k in ("centerline", "left_laneline", "right_laneline")]
        if any(c.shape != (POINTS, 3) for c in curves):
            raise ValueError(f"lane_segment[{i}]: expected curves of shape ({POINTS}, 3), got {[c.shape for c in curves]}")
        rows.append((np.stack(curves), 0, int(s.get("left_laneline_type", 0)), int(s.get("right_laneline_type", 0))))
    n_ls = len(rows)
    for a in ann.get("area") or []:
        if int(a["category"]) == CROSSING:
            rows.append((crossing_segment(np.asarray(a["points"], np.float64)), 1, 0, 0))
    rows = rows[:max_segments]
    n = len(rows)
    topo = np.zeros((n, n), np.float32)
    if n_ls:
        t = np.asarray(ann.get("topology_lsls", []), np.float32)
        if t.shape != (n_ls, n_ls):
            raise ValueError(f"topology_lsls: expected shape ({n_ls}, {n_ls}), got {t.shape}")
        k = min(n_ls, n)
        topo[:k, :k] = t[:k, :k]
    return {
        "segments": np.stack([r[0] for r in rows]) if rows else np.zeros((0, 3, POINTS, 3), np.float32),
        "segment_labels": np.array([r[1] for r in rows], np.int64),
        "left_types": np.array([r[2] for r in rows], np.int64),
        "right_types": np.array([r[3] for r in rows], np.int64),
        "topology_lsls": topo,
    }


__all__ = ["crossing_area", "crossing_segment", "resample", "segment_targets"]

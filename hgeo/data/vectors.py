"""Map elements of a ``-ls.json`` annotation as vector-map model targets.

The elements are those ``hgeo.metrics.vectormap`` scores, read by its own ``gt_vectors``: dividers
(the marked lanelines that separate two lanes, merged and chained), pedestrian crossings (``area``
category 1) and road boundaries (``area`` category 2), in the class order ``VECTOR_CLASSES``. Each is
resampled by arc length to a fixed number of points (MapTR, StreamMapNet): an open polyline (divider,
boundary) from its first to its last point; a closed one (a crossing ring) as that many distinct
points equally spaced around the ring, starting at its first point (``closed`` marks it: the
submission closes the ring again, ``closed_polyline``).
"""

from __future__ import annotations

import numpy as np

from hgeo.data.segments import resample
from hgeo.metrics.io import lanesegment_gt
from hgeo.metrics.validation import VECTOR_CATEGORIES
from hgeo.metrics.vectormap import gt_vectors

#: the vector-map classes, in logit order (the scorer's categories)
VECTOR_CLASSES = VECTOR_CATEGORIES
#: the classes whose elements are closed rings
CLOSED_CLASSES = ("ped_crossing",)
_LS_KEYS = ("lane_segment", "area", "traffic_element", "topology_lsls", "topology_lste")


def ring_points(ring: np.ndarray, n: int) -> np.ndarray:
    """``n`` distinct points equally spaced by arc length around a closed ring, from its first point.

    Shape:
        - ring: :math:`(m, d)`, m >= 2, closed (last point = first) or not; output :math:`(n, d)`.
    """
    ring = np.asarray(ring, np.float64)
    if ring.ndim != 2 or len(ring) < 2:
        raise ValueError(f"ring must be (m, d) with m >= 2, got {ring.shape}")
    if not np.allclose(ring[0], ring[-1]):
        ring = np.concatenate([ring, ring[:1]])
    return resample(ring, n + 1)[:n]


def closed_polyline(points: np.ndarray) -> np.ndarray:
    """A ring's distinct points with the first one repeated last: (n, d) -> (n + 1, d)."""
    points = np.asarray(points)
    return np.concatenate([points, points[:1]])


def vector_targets(ann: dict, num_points: int, max_vectors: int) -> dict[str, np.ndarray]:
    """Model targets of one ``-ls.json`` annotation (module docstring).

    Args:
        ann: the frame's ``annotation`` (``lane_segment`` with laneline types, ``area``).
        num_points: points per element.
        max_vectors: keep at most this many (in class order, then the scorer's order).

    Returns:
        ``vectors (n, num_points, 3)`` float32 metres (ego), ``vector_labels (n,)`` int64 indices into
        ``VECTOR_CLASSES``, ``vector_closed (n,)`` bool.

    Raises:
        ValueError: a malformed annotation (from the scorer's reader, naming the field).
    """
    from hgeo.metrics import GroundTruthError

    frame = {"annotation": {k: [] for k in _LS_KEYS} | dict(ann)}
    try:
        by_class = gt_vectors(lanesegment_gt({"frame": frame}, "frame"))
    except GroundTruthError as e:
        raise ValueError(str(e).replace("GT frame/", "")) from None
    rows = []
    for label, name in enumerate(VECTOR_CLASSES):
        closed = name in CLOSED_CLASSES
        for line in by_class[name]:
            line = np.asarray(line, np.float64)
            if line.shape[1] == 2:
                line = np.concatenate([line, np.zeros((len(line), 1))], 1)
            pts = ring_points(line, num_points) if closed else resample(line, num_points)
            rows.append((pts.astype(np.float32), label, closed))
    rows = rows[:max_vectors]
    return {
        "vectors": np.stack([r[0] for r in rows]) if rows else np.zeros((0, num_points, 3), np.float32),
        "vector_labels": np.array([r[1] for r in rows], np.int64),
        "vector_closed": np.array([r[2] for r in rows], bool),
    }


def ego_pose(meta: dict, where: str) -> np.ndarray:
    """The frame JSON's ``pose`` (ego -> global) as a (4, 4) float64 matrix.

    Raises:
        ValueError: no ``pose`` with a 3x3 ``rotation`` and a 3-vector ``translation`` (naming ``where``).
    """
    try:
        R = np.asarray(meta["pose"]["rotation"], np.float64)
        t = np.asarray(meta["pose"]["translation"], np.float64)
    except (KeyError, TypeError, ValueError):
        raise ValueError(f"{where}: key pose: expected {{rotation: 3x3, translation: 3}} (ego -> global)") from None
    if R.shape != (3, 3) or t.shape != (3,):
        raise ValueError(f"{where}: key pose: expected rotation 3x3 and translation 3, got {R.shape} and {t.shape}")
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R, t
    return T


__all__ = ["CLOSED_CLASSES", "VECTOR_CLASSES", "closed_polyline", "ego_pose", "ring_points", "vector_targets"]

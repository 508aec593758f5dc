"""Vehicle meshes of the render world: the per-frame boxes of ``EgoFrame.actors``.

``VEHICLE_POOLS`` meshes (one paint each) of ``slots`` boxes, with a fixed vertex count so the
renderer can update them in place; unused boxes are parked far below the ground. World frame, metres.
"""

from __future__ import annotations

import math

import numpy as np
import trimesh

VEHICLE_POOLS = 8
PARK_Z = -1000.0
VEHICLE_COLOURS = ((0.7, 0.7, 0.72), (0.05, 0.05, 0.06), (0.45, 0.04, 0.03), (0.1, 0.18, 0.4))


def box_vertices(actors: np.ndarray) -> np.ndarray:
    """(K, 8, 3) corners of world boxes ``[x, y, z, l, w, h, yaw]``, trimesh's unit-box order."""
    unit = np.asarray(trimesh.creation.box(extents=(1, 1, 1)).vertices)  # (8, 3)
    out = np.empty((len(actors), 8, 3))
    for k, (x, y, z, ln, w, h, yaw) in enumerate(actors):
        c, s = math.cos(yaw), math.sin(yaw)
        local = unit * np.array([ln, w, h])
        out[k, :, 0] = x + c * local[:, 0] - s * local[:, 1]
        out[k, :, 1] = y + s * local[:, 0] + c * local[:, 1]
        out[k, :, 2] = z + local[:, 2]
    return out


def _parked(n: int) -> np.ndarray:
    return np.array([[0.0, 0.0, PARK_Z, 0.01, 0.01, 0.01, 0.0]] * n).reshape(n, 7)


def vehicle_vertices(actors: np.ndarray, ego_xyz: np.ndarray, slots: int) -> dict[str, np.ndarray]:
    """Vertices of the ``VEHICLE_POOLS`` vehicle meshes: actor ``i`` goes to pool ``i % pools``.

    When there are more actors than ``pools * slots`` the nearest ones to the ego are kept.
    """
    actors = np.asarray(actors, dtype=np.float64).reshape(-1, 7)
    cap = VEHICLE_POOLS * slots
    if len(actors) > cap:
        d = np.linalg.norm(actors[:, :2] - np.asarray(ego_xyz)[:2], axis=1)
        actors = actors[np.sort(np.argsort(d, kind="stable")[:cap])]
    out = {}
    for p in range(VEHICLE_POOLS):
        mine = actors[p::VEHICLE_POOLS]
        boxes = np.vstack([mine, _parked(slots - len(mine))])
        out[f"vehicle_{p}"] = box_vertices(boxes).reshape(-1, 3)
    return out


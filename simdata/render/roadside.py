"""Roadside scenery of the render world: set-back buildings and trees, placed from a seeded rng.

Meshes are ``(vertices (V, 3), faces (F, 3))`` in the world frame, metres.
"""

from __future__ import annotations

import math

import numpy as np
import trimesh
from scipy.spatial import cKDTree

from simdata.render.meshes import concat, oriented_box

BUILDING_SETBACK, TREE_SETBACK = 12.0, 5.0  # metres from the nearest road / sidewalk point
SCATTER_MARGIN = 80.0   # buildings / trees are scattered this far around the road bounding box


def _scatter(rng, ref: np.ndarray, free: np.ndarray, count: int, setback: float, radius) -> np.ndarray:
    """Up to ``count`` (x, y, r) spots at least ``setback + r`` from every ``free`` point (road,
    sidewalks, poles) and from each other."""
    lo = ref[:, :2].min(axis=0) - SCATTER_MARGIN
    hi = ref[:, :2].max(axis=0) + SCATTER_MARGIN
    tree = cKDTree(free[:, :2])
    xy = rng.uniform(lo, hi, size=(count * 6, 2))
    r = rng.uniform(*radius, size=len(xy))
    d, _ = tree.query(xy)
    keep = d >= setback + r
    chosen: list[tuple[float, float, float]] = []
    for (x, y), rr in zip(xy[keep], r[keep]):
        if len(chosen) >= count:
            break
        if all((x - a) ** 2 + (y - b) ** 2 >= (rr + c + 1.0) ** 2 for a, b, c in chosen):
            chosen.append((float(x), float(y), float(rr)))
    return np.array(chosen).reshape(-1, 3)


def buildings(rng, ref, free, ground_z):
    spots = _scatter(rng, ref, free, 40, BUILDING_SETBACK, (5.0, 11.0))
    meshes = []
    for x, y, r in spots:
        size = (r * 1.4, r * 1.4 * float(rng.uniform(0.6, 1.0)), float(rng.uniform(6.0, 28.0)))
        z0 = ground_z((x, y)) - 0.2
        yaw = float(rng.uniform(0, math.pi))
        meshes.append(oriented_box((x, y, z0 + size[2] / 2), (math.cos(yaw), math.sin(yaw), 0.0), size))
    return concat(meshes)


def trees(rng, ref, free, ground_z):
    spots = _scatter(rng, ref, free, 120, TREE_SETBACK, (1.2, 3.0))
    crown = trimesh.creation.icosphere(subdivisions=1, radius=1.0)
    cv, cf = np.asarray(crown.vertices), np.asarray(crown.faces)
    meshes = []
    for x, y, r in spots:
        z0 = ground_z((x, y)) - 0.1
        trunk_h = float(rng.uniform(1.8, 3.0))
        meshes.append(oriented_box((x, y, z0 + trunk_h / 2), (1, 0, 0), (0.35, 0.35, trunk_h)))
        scale = np.array([r, r, r * float(rng.uniform(1.0, 1.6))])
        meshes.append((cv * scale + np.array([x, y, z0 + trunk_h + scale[2] * 0.8]), cf))
    return concat(meshes)


"""Roadside scenery of the render world: set-back buildings and trees, placed from a seeded rng.

Meshes are ``(vertices (V, 3), faces (F, 3))`` in the world frame, metres.
"""

from __future__ import annotations

import itertools
import math

import numpy as np
import trimesh
from scipy.spatial import cKDTree
from shapely.geometry import LineString, Point

from simdata.render.meshes import box_between, concat, oriented_box
from simdata.roadmap.paint import left_normals, shift_along_normals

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



# --------------------------------------------------------------------------- varied look

BUILDING_SHAPES = ("block", "l_shape", "tower", "gable")
STREET_LIGHT_SPACING = (25.0, 40.0)  # metres between street lights along a road boundary
STREET_LIGHT_HEIGHT = 8.0
STREET_LIGHT_SETBACK = 0.8  # metres outside the road boundary


def _gable(x, y, z0, yaw, lx, ly, wall_h, roof_h):
    """A box of ``lx x ly x wall_h`` with a pitched roof (ridge along x) on top."""
    wall = oriented_box((x, y, z0 + wall_h / 2), (math.cos(yaw), math.sin(yaw), 0.0), (lx, ly, wall_h))
    a, b = lx / 2, ly / 2
    local = np.array([[-a, -b, 0], [a, -b, 0], [a, b, 0], [-a, b, 0], [-a, 0, roof_h], [a, 0, roof_h]])
    c, s = math.cos(yaw), math.sin(yaw)
    v = np.column_stack([x + c * local[:, 0] - s * local[:, 1], y + s * local[:, 0] + c * local[:, 1],
                         z0 + wall_h + local[:, 2]])
    f = np.array([[0, 1, 5], [0, 5, 4], [3, 2, 5], [3, 5, 4], [0, 3, 4], [1, 2, 5]])
    return concat([wall, (v, f)])


def buildings_varied(rng, trng, ref, free, ground_z, tones: int) -> list[tuple[np.ndarray, np.ndarray]]:
    """Set-back buildings of several shapes (``BUILDING_SHAPES``), spread over ``tones`` meshes
    (one facade tone each). ``rng`` draws exactly what :func:`buildings` draws (the same spots,
    footprints, heights and headings as the plain look); ``trng`` the shape and tone."""
    spots = _scatter(rng, ref, free, 40, BUILDING_SETBACK, (5.0, 11.0))
    groups: list[list] = [[] for _ in range(tones)]
    for x, y, r in spots:
        lx, ly, h = r * 1.4, r * 1.4 * float(rng.uniform(0.6, 1.0)), float(rng.uniform(6.0, 28.0))
        z0 = ground_z((x, y)) - 0.2
        yaw = float(rng.uniform(0, math.pi))
        kind = BUILDING_SHAPES[int(trng.integers(len(BUILDING_SHAPES)))]
        d = (math.cos(yaw), math.sin(yaw), 0.0)
        e = np.array([-math.sin(yaw), math.cos(yaw)])
        if kind == "block":
            mesh = oriented_box((x, y, z0 + h / 2), d, (lx, ly, h))
        elif kind == "l_shape":
            h = min(h, 18.0)
            wing = e * ly * 0.25
            mesh = concat([oriented_box((x, y, z0 + h / 2), d, (lx, ly * 0.5, h)),
                           oriented_box((x - d[0] * lx * 0.3 + wing[0], y - d[1] * lx * 0.3 + wing[1], z0 + h * 0.4),
                                        d, (lx * 0.4, ly * 0.5, h * 0.8))])
        elif kind == "tower":
            h = max(h * 1.5, 20.0)
            mesh = concat([oriented_box((x, y, z0 + 2.5), d, (lx, ly, 5.0)),
                           oriented_box((x, y, z0 + h / 2), d, (lx * 0.6, ly * 0.6, h))])
        else:
            wall = 3.0 + 4.0 * (h - 6.0) / 22.0
            mesh = _gable(x, y, z0, yaw, lx * 0.8, ly * 0.8, wall, float(trng.uniform(2.0, 4.0)))
        groups[int(trng.integers(tones))].append(mesh)
    return [concat(g) for g in groups]


def trees_varied(rng, trng, ref, free, ground_z, tones: int) -> tuple[tuple, list]:
    """Set-back vegetation of three kinds: round trees, conifers and bushes: ``(trunks, crowns per
    tone)``. ``rng`` draws exactly what :func:`trees` draws (the same spots and sizes as the plain
    look); ``trng`` the kind and tone."""
    spots = _scatter(rng, ref, free, 120, TREE_SETBACK, (1.2, 3.0))
    crown = trimesh.creation.icosphere(subdivisions=1, radius=1.0)
    cv, cf = np.asarray(crown.vertices), np.asarray(crown.faces)
    cone = trimesh.creation.cone(radius=1.0, height=1.0, sections=8)
    kv, kf = np.asarray(cone.vertices), np.asarray(cone.faces)
    trunks, crowns = [], [[] for _ in range(tones)]
    for x, y, r in spots:
        z0 = ground_z((x, y)) - 0.1
        trunk_h = float(rng.uniform(1.8, 3.0))
        stretch = float(rng.uniform(1.0, 1.6))
        kind = float(trng.random())
        tone = int(trng.integers(tones))
        if kind < 0.5:  # round
            trunks.append(oriented_box((x, y, z0 + trunk_h / 2), (1, 0, 0), (0.35, 0.35, trunk_h)))
            scale = np.array([r, r, r * stretch])
            crowns[tone].append((cv * scale + np.array([x, y, z0 + trunk_h + scale[2] * 0.8]), cf))
        elif kind < 0.8:  # conifer
            trunk_h *= 0.45
            trunks.append(oriented_box((x, y, z0 + trunk_h / 2), (1, 0, 0), (0.3, 0.3, trunk_h)))
            height = r * (2.0 + 2.0 * stretch)
            crowns[tone].append((kv * np.array([r, r, height]) + np.array([x, y, z0 + trunk_h]), kf))
        else:  # bush
            scale = np.array([r, r * (0.4 + 0.4 * stretch), r * 0.5])
            crowns[tone].append((cv * scale + np.array([x, y, z0 + scale[2] * 0.7]), cf))
    return concat(trunks), [concat(c) for c in crowns]


def street_lights(rng, boundaries: list[np.ndarray], road_union, ground_z) -> tuple[np.ndarray, np.ndarray]:
    """Street lights along road boundaries (polylines (N, 3)): a pole ``STREET_LIGHT_SETBACK``
    outside the boundary every ``STREET_LIGHT_SPACING`` metres, an arm reaching 1.5 m towards
    the road and a lamp head, all class pole."""
    meshes = []
    for pts in boundaries:
        if len(pts) < 2:
            continue
        normals = left_normals(pts)
        s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(pts[:, :2], axis=0), axis=1))])
        at = float(rng.uniform(0, STREET_LIGHT_SPACING[0]))
        while at < s[-1]:
            k = int(np.searchsorted(s, at))
            k = min(k, len(pts) - 1)
            p, n = pts[k], np.append(normals[k], 0.0)
            out = -n if road_union is not None and road_union.contains(Point(*(p + n * 1.0)[:2])) else n
            foot = p + out * STREET_LIGHT_SETBACK
            if road_union is None or road_union.distance(Point(*foot[:2])) > 0.5:
                z = ground_z(foot)
                base = np.array([foot[0], foot[1], z - 0.1])
                top = np.array([foot[0], foot[1], z + STREET_LIGHT_HEIGHT])
                tip = top - out * 1.5
                meshes += [box_between(base, top, size=0.16), box_between(top, tip, size=0.1),
                           oriented_box(tip + np.array([0, 0, -0.1]), (out[0], out[1], 0.0), (0.6, 0.3, 0.15))]
            at += float(rng.uniform(*STREET_LIGHT_SPACING))
    return concat(meshes)


def walls(rng, boundaries: list[np.ndarray], road_union, count: int = 8) -> tuple[np.ndarray, np.ndarray]:
    """Low walls / fences (1.0-1.8 m) in runs of 8-25 m, 5-7 m outside road boundaries and
    clear of the road by at least 3 m (class building)."""
    meshes = []
    long = [b for b in boundaries if len(b) >= 2 and LineString(b[:, :2]).length > 30.0]
    for _ in range(count if long else 0):
        pts = long[int(rng.integers(len(long)))]
        s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(pts[:, :2], axis=0), axis=1))])
        a = float(rng.uniform(0, max(s[-1] - 10.0, 1.0)))
        b = min(s[-1], a + float(rng.uniform(8.0, 25.0)))
        run = pts[(s >= a) & (s <= b)]
        if len(run) < 2:
            continue
        off = float(rng.uniform(5.0, 7.0))
        for side in (off, -off):
            line = shift_along_normals(run, side)
            if road_union is None or road_union.distance(LineString(line[:, :2])) > 3.0:
                break
        else:
            continue
        h = float(rng.uniform(1.0, 1.8))
        for p, q in itertools.pairwise(line):
            if np.linalg.norm(q[:2] - p[:2]) < 0.05:
                continue
            mid = (p + q) / 2
            meshes.append(oriented_box((mid[0], mid[1], mid[2] - 0.1 + h / 2), q - p,
                                       (float(np.linalg.norm(q[:2] - p[:2])) + 0.05, 0.2, h)))
    return concat(meshes)

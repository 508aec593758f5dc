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



# --------------------------------------------------------------------------- varied look: shaped vehicles

#: (length, width, height) ranges in metres per body class
VEHICLE_SIZES = {
    "car": ((4.1, 4.8), (1.72, 1.85), (1.38, 1.52)),
    "suv": ((4.4, 5.0), (1.82, 2.0), (1.62, 1.8)),
    "van": ((4.8, 5.6), (1.9, 2.05), (1.95, 2.4)),
    "truck": ((6.5, 8.5), (2.3, 2.5), (2.9, 3.4)),
    "bus": ((10.0, 12.0), (2.5, 2.55), (2.9, 3.2)),
}
#: the materials of a shaped vehicle; ``body`` takes the pool's paint
VEHICLE_MESHES = ("body", "glass", "tyre", "light_front", "light_rear", "cargo")
VEHICLE_MATERIALS = {"glass": (0.02, 0.025, 0.03), "tyre": (0.015, 0.015, 0.015),
                     "light_front": (0.8, 0.8, 0.7), "light_rear": (0.5, 0.02, 0.02), "cargo": (0.6, 0.6, 0.58)}


def _box(x0, x1, y0, y1, z0, z1) -> tuple[np.ndarray, np.ndarray]:
    b = trimesh.creation.box(bounds=[[x0, y0, z0], [x1, y1, z1]])
    return np.asarray(b.vertices), np.asarray(b.faces)


def _wheel(x, y, r, width) -> tuple[np.ndarray, np.ndarray]:
    c = trimesh.creation.cylinder(radius=r, height=width, sections=10)
    v = np.asarray(c.vertices)[:, [0, 2, 1]] + np.array([x, y, r])  # axis along y
    return v, np.asarray(c.faces)


def _join(meshes):
    meshes = [m for m in meshes if len(m[1])]
    offsets = np.cumsum([0] + [len(v) for v, _ in meshes[:-1]])
    return (np.concatenate([v for v, _ in meshes]), np.concatenate([f + o for (_, f), o in zip(meshes, offsets)]))


def vehicle_template(kind: str, rng: np.random.Generator) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """One shaped vehicle: ``{mesh: (vertices, faces)}`` for the ``VEHICLE_MESHES`` it has.

    Local frame: x forward, y left, z up, origin on the ground under the centre; sizes drawn from
    ``VEHICLE_SIZES[kind]``. A car / SUV is a lower body, a glass cabin and a painted roof; a van,
    a bus and a truck's cab are a body with a glass band just proud of it (windows on every side).
    Every class has four wheels and front / rear lamps.
    """
    (l0, l1), (w0, w1), (h0, h1) = VEHICLE_SIZES[kind]
    ln, w, h = float(rng.uniform(l0, l1)), float(rng.uniform(w0, w1)), float(rng.uniform(h0, h1))
    big = kind in ("truck", "bus")
    r = 0.5 if big else (0.38 if kind == "van" else 0.33)
    c = r * 0.6  # ground clearance
    hx, hy = ln / 2, w / 2
    out = {k: [] for k in VEHICLE_MESHES}
    if kind in ("car", "suv"):
        belt = c + (0.42 if kind == "car" else 0.48) * (h - c)
        cab = float(rng.uniform(0.48, 0.56)) * ln if kind == "car" else float(rng.uniform(0.58, 0.66)) * ln
        shift = -0.06 * ln if kind == "car" else -0.1 * ln
        out["body"].append(_box(-hx, hx, -hy, hy, c, belt))
        out["glass"].append(_box(shift - cab / 2, shift + cab / 2, -hy + 0.08, hy - 0.08, belt, h - 0.05))
        out["body"].append(_box(shift - cab / 2 + 0.05, shift + cab / 2 - 0.05, -hy + 0.1, hy - 0.1, h - 0.05, h))
    elif kind == "truck":
        cab_l = 2.2
        out["body"].append(_box(hx - cab_l, hx, -hy, hy, c, 0.85 * h))
        out["glass"].append(_box(hx - cab_l + 0.3, hx + 0.02, -hy - 0.02, hy + 0.02, 0.55 * h, 0.78 * h))
        out["cargo"].append(_box(-hx, hx - cab_l - 0.15, -hy, hy, c + 0.3, h))
    else:  # van, bus
        out["body"].append(_box(-hx, hx, -hy, hy, c, h))
        lo, hi = (0.45, 0.85) if kind == "bus" else (0.55, 0.82)
        out["glass"].append(_box(-hx + 0.3, hx + 0.02, -hy - 0.02, hy + 0.02, lo * h, hi * h))
    axle = hx - (0.9 if not big else 1.6)
    for x in (axle, -axle if kind != "truck" else -hx + 1.3):
        for y in (hy - 0.12, -hy + 0.12):
            out["tyre"].append(_wheel(x, y, r, 0.24))
    lamp_z = c + (0.35 if big else 0.6) * (min(h, 1.5) - c)
    for y in (hy - 0.28, -hy + 0.28):
        out["light_front"].append(_box(hx - 0.02, hx + 0.02, y - 0.14, y + 0.14, lamp_z - 0.05, lamp_z + 0.05))
        out["light_rear"].append(_box(-hx - 0.02, -hx + 0.02, y - 0.12, y + 0.12, lamp_z - 0.06, lamp_z + 0.06))
    return {k: _join(v) for k, v in out.items() if v}


def place(local: np.ndarray, x: float, y: float, z0: float, yaw: float) -> np.ndarray:
    """Template vertices (local frame) at a ground point ``(x, y, z0)`` with heading ``yaw``."""
    c, s = math.cos(yaw), math.sin(yaw)
    out = np.empty_like(local)
    out[:, 0] = x + c * local[:, 0] - s * local[:, 1]
    out[:, 1] = y + s * local[:, 0] + c * local[:, 1]
    out[:, 2] = z0 + local[:, 2]
    return out


class Fleet:
    """Shaped vehicles for the per-frame actors: ``VEHICLE_POOLS * slots`` fixed templates.

    Slot ``j`` of pool ``p`` (actor ``i`` goes to pool ``i % pools``, as :func:`vehicle_vertices`)
    holds one template whose class is drawn from ``classes``; every frame moves the templates
    to their actors' ground points (``z - h / 2``) and headings, and parks the unused ones at
    ``PARK_Z``. Meshes: ``vehicle_{p}`` (bodies in pool ``p``'s paint) and ``vehicle_{material}``
    for the other ``VEHICLE_MESHES``; every vertex count is fixed.

    Args:
        slots: vehicles per pool.
        classes: ``((class, weight), ...)``.
        rng: draws the classes and sizes.
    """

    def __init__(self, slots: int, classes, rng: np.random.Generator):
        names, weights = zip(*classes)
        p = np.asarray(weights, float) / np.sum(weights)
        self.slots = slots
        self.kinds = [names[int(rng.choice(len(names), p=p))] for _ in range(VEHICLE_POOLS * slots)]
        self.templates = [vehicle_template(k, rng) for k in self.kinds]
        self.meshes: dict[str, tuple[np.ndarray, np.ndarray, np.ndarray]] = {}  # name -> (local v, faces, slot)
        groups = {f"vehicle_{q}": [] for q in range(VEHICLE_POOLS)}
        groups.update({f"vehicle_{m}": [] for m in VEHICLE_MESHES[1:]})
        for g, tpl in enumerate(self.templates):
            pool = g // slots
            for m, (v, f) in tpl.items():
                groups[f"vehicle_{pool}" if m == "body" else f"vehicle_{m}"].append((v, f, g))
        for name, items in groups.items():
            if not items:
                continue
            offsets = np.cumsum([0] + [len(v) for v, _, _ in items[:-1]])
            self.meshes[name] = (np.concatenate([v for v, _, _ in items]),
                                 np.concatenate([f + o for (_, f, _), o in zip(items, offsets)]),
                                 np.concatenate([np.full(len(v), g) for v, _, g in items]))

    def vertices(self, actors: np.ndarray, ego_xyz: np.ndarray) -> dict[str, np.ndarray]:
        """``{mesh name: (V, 3) world vertices}`` for one frame's actors ``[x, y, z, l, w, h, yaw]``."""
        actors = np.asarray(actors, dtype=np.float64).reshape(-1, 7)
        cap = VEHICLE_POOLS * self.slots
        if len(actors) > cap:
            d = np.linalg.norm(actors[:, :2] - np.asarray(ego_xyz)[:2], axis=1)
            actors = actors[np.sort(np.argsort(d, kind="stable")[:cap])]
        pose = np.tile(np.array([0.0, 0.0, PARK_Z, 0.0]), (cap, 1))
        for p in range(VEHICLE_POOLS):
            mine = actors[p::VEHICLE_POOLS]
            g = p * self.slots + np.arange(len(mine))
            pose[g] = np.column_stack([mine[:, 0], mine[:, 1], mine[:, 2] - mine[:, 5] / 2, mine[:, 6]])
        out = {}
        for name, (local, _, slot) in self.meshes.items():
            x, y, z0, yaw = (pose[slot, k] for k in range(4))
            c, s = np.cos(yaw), np.sin(yaw)
            out[name] = np.column_stack([x + c * local[:, 0] - s * local[:, 1], y + s * local[:, 0] + c * local[:, 1],
                                         z0 + local[:, 2]])
        return out


PARKED_PITCH = (6.0, 8.0)      # metres between kerb-side parking slots
PARKED_MAX_SPEED = 16.7        # m/s: no parking beside faster lanes (motorways, ramps)
PARKED_JUNCTION_CLEARANCE = 10.0  # metres from any junction polygon


def parked_spots(rng: np.random.Generator, boundaries: list[np.ndarray], road_union, junctions, lanes,
                 keep_clear: np.ndarray, probability: float) -> list[tuple[float, float, float, float]]:
    """Kerb-side parking: ``(x, y, z_ground, yaw)`` of parked cars just outside the road boundaries.

    A slot every ``PARKED_PITCH`` metres along each road-boundary polyline holds a car with
    ``probability``, 1.1 m outside the boundary (the whole car off the lanes), unless it is within
    ``PARKED_JUNCTION_CLEARANCE`` of a junction, beside a lane faster than ``PARKED_MAX_SPEED``,
    on a bend, or within 3 m of a ``keep_clear`` point (poles, traffic elements).

    Args:
        boundaries: road-boundary polylines (N, 3).
        road_union: shapely union of the lanes.
        junctions: shapely union of the junction polygons (or None).
        lanes: the road map's lanes (speed limits).
        keep_clear: (K, 3) points.
        probability: chance that a slot is taken.
    """
    from scipy.spatial import cKDTree
    from shapely.affinity import rotate, translate
    from shapely.geometry import Point, box

    from simdata.roadmap.paint import left_normals

    if probability <= 0 or road_union is None:
        return []
    lane_pts = [(lane.centerline[:, :2], lane.speed) for lane in lanes if not lane.is_intersection_or_connector]
    if not lane_pts:
        return []
    speed_tree = cKDTree(np.concatenate([p for p, _ in lane_pts]))
    speeds = np.concatenate([np.full(len(p), s) for p, s in lane_pts])
    clear = cKDTree(keep_clear[:, :2]) if len(keep_clear) else None
    out = []
    for pts in boundaries:
        if len(pts) < 3:
            continue
        normals = left_normals(pts)
        s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(pts[:, :2], axis=0), axis=1))])
        at = float(rng.uniform(3.0, 6.0))
        while at < s[-1] - 3.0:
            k = min(int(np.searchsorted(s, at)), len(pts) - 1)
            at += float(rng.uniform(*PARKED_PITCH))
            if rng.random() >= probability:
                continue
            a, b = np.searchsorted(s, s[k] - 3.0), min(np.searchsorted(s, s[k] + 3.0), len(pts) - 1)
            t0, t1 = pts[min(a + 1, len(pts) - 1)] - pts[a], pts[b] - pts[max(b - 1, 0)]
            if np.dot(t0[:2], t1[:2]) < 0.97 * np.linalg.norm(t0[:2]) * np.linalg.norm(t1[:2]):
                continue  # a bend
            p, n = pts[k], np.append(normals[k], 0.0)
            out_dir = -n if road_union.contains(Point(*(p + n * 1.0)[:2])) else n
            c = p + out_dir * 1.1
            if junctions is not None and junctions.distance(Point(*c[:2])) < PARKED_JUNCTION_CLEARANCE:
                continue
            if speeds[speed_tree.query(c[:2])[1]] > PARKED_MAX_SPEED:
                continue
            if clear is not None and clear.query(c[:2])[0] < 3.0:
                continue
            yaw = math.atan2(t0[1], t0[0]) + (math.pi if rng.random() < 0.5 else 0.0)
            foot = translate(rotate(box(-2.4, -0.95, 2.4, 0.95), yaw, use_radians=True, origin=(0, 0)), c[0], c[1])
            if foot.intersects(road_union):
                continue
            out.append((float(c[0]), float(c[1]), float(p[2]), float(yaw)))
    return out


def parked_meshes(spots, rng: np.random.Generator, pools: int) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Static car / SUV / van templates at ``spots``: ``{"parked_{p}" (bodies in paint p % pools),
    "parked_{material}": (vertices, faces)}``."""
    groups: dict[str, list] = {}
    for k, (x, y, z, yaw) in enumerate(spots):
        kind = ("car", "car", "car", "suv", "van")[int(rng.integers(5))]
        for m, (v, f) in vehicle_template(kind, rng).items():
            name = f"parked_{k % pools}" if m == "body" else f"parked_{m}"
            groups.setdefault(name, []).append((place(v, x, y, z, yaw), f))
    return {name: _join(items) for name, items in groups.items()}

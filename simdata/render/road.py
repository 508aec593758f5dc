"""Road-surface meshes of the render world: lanes and junctions, paint, crossings, stop lines,
kerbs and sidewalks, and the terrain around them.

Every function returns ``(vertices (V, 3), faces (F, 3))`` in the world frame (SUMO network
frame: x east, y north, z up), metres; ``simdata.render.world`` tags them with classes.
"""

from __future__ import annotations

import numpy as np
import shapely
from scipy.spatial import cKDTree
from shapely.geometry import LineString, Point, Polygon
from shapely.ops import unary_union

from simdata.geometry import densify_polyline, resample_polyline
from simdata.records import AreaCategory, RoadMap
from simdata.render.meshes import concat, plane_z, polygon_mesh, ribbon, strip
from simdata.roadmap.paint import (
    BOUNDARY_BAND_WIDTH,
    DOUBLE_YELLOW_WIDTH,
    MARKING_WIDTH,
    STOP_LINE_WIDTH,
    left_normals,
    marking_lines,
    shift_along_normals,
)

BOUNDARY_BAND_HEIGHT = 0.04  # the raised band beside a road boundary: low, so that it hides little of the road
ZEBRA_BAR, ZEBRA_GAP = 0.5, 0.5
MARKING_LIFT = 0.01  # markings float this far above the road surface
SIDEWALK_KERB_HEIGHT = 0.12  # the sidewalk top above the road; its vertical faces are the kerbs
SIDEWALK_KERB_ROAD_GAP = 0.5  # m: a sidewalk kerb face this close to the lanes is the road boundary
GROUND_DROP = 0.04   # terrain lies this far below the nearest road point
GROUND_MARGIN, GROUND_STEP = 250.0, 10.0


def road_surface(roadmap: RoadMap, net) -> tuple[np.ndarray, np.ndarray]:
    pieces = []
    for lane in roadmap.lanes:
        n = max(len(lane.left_laneline), len(lane.right_laneline),
                int(np.linalg.norm(np.diff(lane.centerline, axis=0), axis=1).sum() / 2.0) + 2)
        pieces.append(strip(resample_polyline(lane.left_laneline, n), resample_polyline(lane.right_laneline, n)))
    for node in net.getNodes():
        shape = node.getShape3D() if hasattr(node, "getShape3D") else None
        if not shape or len(shape) < 3:
            continue
        ring = np.asarray(shape, dtype=np.float64)
        poly = Polygon(ring[:, :2]).buffer(0)
        if poly.is_empty or poly.area < 1.0:
            continue
        z_of = plane_z(ring)
        v, f = polygon_mesh(poly, lambda xy, z_of=z_of: z_of(xy) - 0.005)
        pieces.append((v, f))
    return concat(pieces)


def markings(roadmap: RoadMap):
    """(dashed, solid white, double yellow) meshes."""
    lines = marking_lines(roadmap)
    return (concat([ribbon(p, MARKING_WIDTH, MARKING_LIFT) for p in lines["dashed_white"]]),
            concat([ribbon(p, MARKING_WIDTH, MARKING_LIFT) for p in lines["solid_white"]]),
            concat([ribbon(p, DOUBLE_YELLOW_WIDTH, MARKING_LIFT) for p in lines["double_yellow"]]))


def boundary_bands(roadmap: RoadMap, road_union) -> tuple[np.ndarray, np.ndarray]:
    """A raised (``BOUNDARY_BAND_HEIGHT``) ``BOUNDARY_BAND_WIDTH`` band just outside every ROAD_BOUNDARY polyline,
    minus anything over a lane (boundaries cut across junction corners' turning paths)."""
    pieces = []
    keep_out = road_union.buffer(0.05) if road_union is not None else None
    caps = [LineString([lane.left_laneline[k, :2], lane.right_laneline[k, :2]]).buffer(0.6)
            for lane in roadmap.lanes if not lane.is_intersection_or_connector for k in (0, -1)]
    if caps:  # no band across the open ends of the mapped road
        keep_out = unary_union(caps + ([keep_out] if keep_out is not None else []))
    for area in roadmap.areas:
        if area.category != AreaCategory.ROAD_BOUNDARY:
            continue
        pts = densify_polyline(area.points, 1.0)
        if len(pts) < 2:
            continue
        probe = shift_along_normals(pts, BOUNDARY_BAND_WIDTH)[len(pts) // 2]
        side = -1.0 if keep_out is not None and keep_out.contains(Point(*probe[:2])) else 1.0
        band = Polygon(np.vstack([shift_along_normals(pts, side * 0.02)[:, :2],
                                  shift_along_normals(pts, side * (BOUNDARY_BAND_WIDTH + 0.02))[::-1, :2]])).buffer(0)
        if keep_out is not None:
            band = band.difference(keep_out)
        if band.is_empty:
            continue
        near = cKDTree(pts[:, :2])

        def z_of(xy, near=near, pts=pts):
            return pts[near.query(xy)[1], 2]

        pieces.append(polygon_mesh(band, lambda xy, z_of=z_of: z_of(xy) + BOUNDARY_BAND_HEIGHT))
    return concat(pieces)




def stop_lines(roadmap: RoadMap) -> tuple[np.ndarray, np.ndarray]:
    return concat([ribbon(sl.points, STOP_LINE_WIDTH, MARKING_LIFT) for sl in roadmap.stop_lines])


def zebra(ring: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Zebra bars of one crossing polygon: bars along its short side, spaced along its long side."""
    poly = Polygon(ring[:, :2]).buffer(0)
    if poly.is_empty or poly.area < 0.5:
        return np.zeros((0, 3)), np.zeros((0, 3), dtype=np.int64)
    rect = np.asarray(poly.minimum_rotated_rectangle.exterior.coords)[:4]
    e0, e1 = rect[1] - rect[0], rect[2] - rect[1]
    along, across = (e0, e1) if np.linalg.norm(e0) >= np.linalg.norm(e1) else (e1, e0)
    length = float(np.linalg.norm(along))
    a = along / length
    c = across / np.linalg.norm(across)
    origin = rect.mean(axis=0) - a * length / 2
    span = float(np.linalg.norm(across))
    z_of = plane_z(ring)
    bars = []
    pitch = ZEBRA_BAR + ZEBRA_GAP
    n = int(length // pitch)
    start = (length - (n * pitch - ZEBRA_GAP)) / 2
    for k in range(n):
        s0 = start + k * pitch
        corners = [origin + a * s0 - c * span, origin + a * (s0 + ZEBRA_BAR) - c * span,
                   origin + a * (s0 + ZEBRA_BAR) + c * span, origin + a * s0 + c * span]
        bar = Polygon(corners).intersection(poly.buffer(-0.1))
        if not bar.is_empty:
            bars.append(polygon_mesh(bar, lambda xy: z_of(xy) + MARKING_LIFT))
    return concat(bars)


def crosswalks(roadmap: RoadMap) -> tuple[np.ndarray, np.ndarray]:
    return concat([zebra(a.points) for a in roadmap.areas if a.category == AreaCategory.PEDESTRIAN_CROSSING])


def _is_sidewalk(lane) -> bool:
    return lane.allows("pedestrian") and not lane.allows("passenger")


def _ring(poly) -> np.ndarray:
    """(N, 2) exterior ring of a polygon, resampled to about 1 m steps."""
    ring = np.asarray(poly.exterior.coords, dtype=np.float64)[:, :2]
    return densify_polyline(np.column_stack([ring, np.zeros(len(ring))]), 1.0)[:, :2]


def sidewalks(net, road_union=None, boundaries=None) -> tuple[tuple, tuple, tuple]:
    """Sidewalk tops (raised ``SIDEWALK_KERB_HEIGHT``) and their vertical kerb faces: ``(tops, road_kerbs,
    outer_kerbs)``. A kerb face is road-facing (the road boundary) where it runs within
    ``SIDEWALK_KERB_ROAD_GAP`` of the lanes or of a ROAD_BOUNDARY polyline (``boundaries``, which also
    follow the junction corners); the other faces (sidewalk -> terrain) are not a road boundary.
    Sidewalks and walking areas never cover a lane: where SUMO's sidewalk overlaps the road (beside
    a turn-lane taper) the top is clipped to the road's edge and its kerb follows the clip."""

    tops, kerbs, outer = [], [], []

    def kerb_faces(line: np.ndarray, z_of) -> None:
        """Vertical faces along ``line`` (N, 2), split into road-facing and outer runs."""
        if len(line) < 2:
            return
        mid = 0.5 * (line[1:] + line[:-1])
        pts = shapely.points(mid)
        road = np.zeros(len(mid), bool) if road_union is not None or boundaries is not None else np.ones(len(mid), bool)
        for geom in (road_union, boundaries):
            if geom is not None:
                road |= shapely.distance(geom, pts) < SIDEWALK_KERB_ROAD_GAP
        start = 0
        for k in range(1, len(mid) + 1):
            if k == len(mid) or road[k] != road[start]:
                run = line[start:k + 1]
                z = z_of(run)
                face = strip(np.column_stack([run, z - 0.05]), np.column_stack([run, z + SIDEWALK_KERB_HEIGHT]))
                (kerbs if road[start] else outer).append(face)
                start = k

    for edge in net.getEdges(withInternal=True):
        fn = edge.getFunction()
        if fn == "crossing":
            continue
        for lane in edge.getLanes():
            shape = np.asarray(lane.getShape3D(), dtype=np.float64)
            if len(shape) < 2:
                continue
            if fn == "walkingarea":
                if len(shape) >= 3:
                    poly = Polygon(shape[:, :2]).buffer(0)
                    if road_union is not None:
                        poly = poly.difference(road_union)
                    z_of = plane_z(shape)
                    tops.append(polygon_mesh(poly, lambda xy, z_of=z_of: z_of(xy) + SIDEWALK_KERB_HEIGHT))
                    for piece in getattr(poly, "geoms", [poly]):
                        if piece.geom_type == "Polygon" and piece.area >= 0.05:
                            kerb_faces(_ring(piece), z_of)
                continue
            if fn != "" or not _is_sidewalk(lane):
                continue
            pts = densify_polyline(shape, 2.0)
            w = lane.getWidth()
            n = np.column_stack([left_normals(pts) * (0.5 * w), np.zeros(len(pts))])
            band = Polygon(np.vstack([(pts + n)[:, :2], (pts - n)[::-1, :2]])).buffer(0)
            near = cKDTree(pts[:, :2])

            def z_of(xy, near=near, pts=pts):
                return pts[near.query(np.asarray(xy)[:, :2])[1], 2]

            if road_union is None or band.intersection(road_union).area < 0.05:
                tops.append(ribbon(pts, w, SIDEWALK_KERB_HEIGHT))
                for side in (pts + n, pts - n):
                    kerb_faces(side[:, :2], z_of)
                continue
            clipped = band.difference(road_union)
            for piece in getattr(clipped, "geoms", [clipped]):
                if piece.geom_type != "Polygon" or piece.area < 0.05:
                    continue
                tops.append(polygon_mesh(piece, lambda xy, z_of=z_of: z_of(xy) + SIDEWALK_KERB_HEIGHT))
                kerb_faces(_ring(piece), z_of)
    return concat(tops), concat(kerbs), concat(outer)


def ground(road_points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    lo = road_points[:, :2].min(axis=0) - GROUND_MARGIN
    hi = road_points[:, :2].max(axis=0) + GROUND_MARGIN
    xs = np.arange(lo[0], hi[0] + GROUND_STEP, GROUND_STEP)
    ys = np.arange(lo[1], hi[1] + GROUND_STEP, GROUND_STEP)
    gx, gy = np.meshgrid(xs, ys)
    xy = np.column_stack([gx.ravel(), gy.ravel()])
    tree = cKDTree(road_points[:, :2])
    _, idx = tree.query(xy, k=min(8, len(road_points)))
    idx = np.atleast_2d(idx)
    z = road_points[idx, 2].min(axis=1) - GROUND_DROP
    v = np.column_stack([xy, z])
    nx = len(xs)
    faces = []
    for j in range(len(ys) - 1):
        i = np.arange(nx - 1) + j * nx
        faces += [np.stack([i, i + 1, i + nx + 1], 1), np.stack([i, i + nx + 1, i + nx], 1)]
    return v, np.concatenate(faces)



# --------------------------------------------------------------------------- varied look: textured surfaces


def _along(points: np.ndarray) -> np.ndarray:
    """(N,) cumulative xy distance along a polyline."""
    return np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(points[:, :2], axis=0), axis=1))])


def concat_uv(meshes: list[tuple[np.ndarray, np.ndarray, np.ndarray]]):
    """``concat`` of ``(vertices, faces, uv)`` triples (the uv rows follow their vertices)."""
    meshes = [m for m in meshes if len(m[1])]
    if not meshes:
        return np.zeros((0, 3)), np.zeros((0, 3), dtype=np.int64), np.zeros((0, 2))
    offsets = np.cumsum([0] + [len(v) for v, _, _ in meshes[:-1]])
    return (np.concatenate([v for v, _, _ in meshes]).astype(np.float64),
            np.concatenate([f + o for (_, f, _), o in zip(meshes, offsets)]).astype(np.int64),
            np.concatenate([uv for _, _, uv in meshes]).astype(np.float64))


def xy_uv(vertices: np.ndarray, tile: float) -> np.ndarray:
    """(V, 2) planar texture coordinates: world x, y over ``tile`` metres."""
    return np.asarray(vertices, np.float64)[:, :2] / float(tile)


def lane_strips_uv(roadmap: RoadMap, tile: float):
    """The non-junction lanes as strips with lane texture coordinates (``u`` 0 on the left border,
    1 on the right; ``v`` = distance along / ``tile``), and the junction-internal lanes without
    them: ``((vertices, faces, uv), (vertices, faces))``."""
    lanes, internal = [], []
    for lane in roadmap.lanes:
        n = max(len(lane.left_laneline), len(lane.right_laneline),
                int(np.linalg.norm(np.diff(lane.centerline, axis=0), axis=1).sum() / 2.0) + 2)
        left, right = resample_polyline(lane.left_laneline, n), resample_polyline(lane.right_laneline, n)
        v, f = strip(left, right)
        if lane.is_intersection_or_connector:
            internal.append((v, f))
            continue
        s = _along(0.5 * (left + right)) / tile
        uv = np.vstack([np.column_stack([np.zeros(n), s]), np.column_stack([np.ones(n), s])])
        lanes.append((v, f, uv))
    return concat_uv(lanes), concat(internal)


def junction_areas(net) -> tuple[np.ndarray, np.ndarray]:
    """SUMO junction polygons, 5 mm below the lanes (as in :func:`road_surface`)."""
    pieces = []
    for node in net.getNodes():
        shape = node.getShape3D() if hasattr(node, "getShape3D") else None
        if not shape or len(shape) < 3:
            continue
        ring = np.asarray(shape, dtype=np.float64)
        poly = Polygon(ring[:, :2]).buffer(0)
        if poly.is_empty or poly.area < 1.0:
            continue
        z_of = plane_z(ring)
        pieces.append(polygon_mesh(poly, lambda xy, z_of=z_of: z_of(xy) - 0.005))
    return concat(pieces)


def ribbon_uv(points: np.ndarray, width: float, lift: float, tile: float, v0: float = 0.0):
    """:func:`ribbon` with ``u`` across (0 left, 1 right) and ``v = v0 + distance / tile``."""
    v, f = ribbon(points, width, lift)
    s = v0 + _along(points) / tile
    n = len(points)
    return v, f, np.vstack([np.column_stack([np.zeros(n), s]), np.column_stack([np.ones(n), s])])


def markings_uv(roadmap: RoadMap, rng: np.random.Generator, dash_missing: float, tile: float) -> dict:
    """The paint of :func:`markings` with texture coordinates, each ribbon at a random ``v``
    phase; a ``dash_missing`` fraction of the dashes goes to ``dashed_gone`` (drawn almost
    entirely worn away; still a dashed divider in the labels):
    ``{"dashed" | "dashed_gone" | "solid" | "yellow": (vertices, faces, uv)}``."""
    lines = marking_lines(roadmap)
    out = {"dashed": [], "dashed_gone": [], "solid": [], "yellow": []}
    for p in lines["dashed_white"]:
        gone = rng.random() < dash_missing
        out["dashed_gone" if gone else "dashed"].append(ribbon_uv(p, MARKING_WIDTH, MARKING_LIFT, tile, rng.random()))
    for p in lines["solid_white"]:
        out["solid"].append(ribbon_uv(p, MARKING_WIDTH, MARKING_LIFT, tile, rng.random()))
    for p in lines["double_yellow"]:
        out["yellow"].append(ribbon_uv(p, DOUBLE_YELLOW_WIDTH, MARKING_LIFT, tile, rng.random()))
    return {k: concat_uv(v) for k, v in out.items()}


def junction_joints(net, width: float = 0.12, lift: float = 0.004) -> tuple[np.ndarray, np.ndarray]:
    """Dark sealed joints: thin bands along every junction polygon's outline, just above the road."""
    pieces = []
    for node in net.getNodes():
        shape = node.getShape3D() if hasattr(node, "getShape3D") else None
        if not shape or len(shape) < 3:
            continue
        ring = np.asarray(shape, dtype=np.float64)
        if Polygon(ring[:, :2]).buffer(0).area < 1.0:
            continue
        closed = densify_polyline(np.vstack([ring, ring[:1]]), 1.0)
        if len(closed) >= 2:
            pieces.append(ribbon(closed, width, lift))
    return concat(pieces)

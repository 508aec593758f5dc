"""Pedestrian crossings and road boundaries as world-frame ``Area`` records.

Road boundary method: the drivable surface is the union of every kept lane's polygon
(left laneline + reversed right laneline; normal and junction-internal lanes), closed by
a small morphological buffer so seams between adjacent lanes vanish. Its rings are the
boundaries, except holes lying inside a junction shape (gaps between turning lanes, not
road edges) and sliver holes. Rings are oriented (exterior counter-clockwise, holes clockwise,
so the drivable side is always on the left), simplified, and cut into pieces of at most
``BOUNDARY_PIECE_LENGTH`` metres. z comes from the nearest point of the lane centerlines
(sampled every ``Z_SAMPLE_STEP`` m, so a constant grade stays a constant grade).

Short pieces: a ring is cut into ``ceil(length / BOUNDARY_PIECE_LENGTH)`` pieces of equal
arc length, so a cut ring never leaves a sliver (every piece of a cut ring is longer than
half of ``BOUNDARY_PIECE_LENGTH``); a ring shorter than ``MIN_BOUNDARY_LENGTH`` (1 m) is
not a road edge but a seam of the lane union, and is dropped whole.
"""

from __future__ import annotations

import numpy as np
import shapely
from scipy.spatial import cKDTree
from shapely.geometry import LineString, Polygon
from shapely.geometry.polygon import orient

from simdata.geometry import densify_polyline
from simdata.records import Area, AreaCategory, Lane

BOUNDARY_PIECE_LENGTH = 50.0  # metres
MIN_BOUNDARY_LENGTH = 1.0  # metres; shorter boundary rings are dropped
_CLOSING = 0.05  # metres, buffer out/in to fuse lane seams
_MIN_HOLE_AREA = 1.0  # m^2, smaller holes are seams
_SIMPLIFY = 0.02  # metres
Z_SAMPLE_STEP = 0.5  # metres between the centerline points that boundary heights are taken from


def crossing_areas(net) -> list[Area]:
    """One closed polygon per SUMO crossing edge: its lane buffered by half its width (flat caps)."""
    areas = []
    for edge in net.getEdges(withInternal=True):
        if edge.getFunction() != "crossing":
            continue
        sumo_lane = edge.getLanes()[0]
        line = LineString(sumo_lane.getShape())
        if line.length < 1e-6:
            continue
        ring = orient(line.buffer(0.5 * sumo_lane.getWidth(), cap_style="flat"), 1.0).exterior
        z = edge.getFromNode().getCoord3D()[2]
        xy = np.asarray(ring.coords)
        areas.append(Area(id=edge.getID(), category=AreaCategory.PEDESTRIAN_CROSSING,
                          points=np.column_stack([xy, np.full(len(xy), z)])))
    return areas


def lane_polygon(lane: Lane) -> Polygon:
    """The lane's surface: left border forward, right border backward (repaired if self-crossing)."""
    ring = np.vstack([lane.left_laneline[:, :2], lane.right_laneline[::-1, :2]])
    poly = Polygon(ring)
    return poly if poly.is_valid else shapely.make_valid(poly).buffer(0)


def junction_polygons(net) -> list[Polygon]:
    """Junction shapes (slightly grown), used to tell junction-internal gaps from real holes."""
    polys = []
    for node in net.getNodes():
        shape = node.getShape()
        if len(shape) >= 3:
            poly = Polygon(shape)
            polys.append((poly if poly.is_valid else poly.buffer(0)).buffer(0.5))
    return polys


def drivable_surface(lanes: list[Lane]):
    """Union of all lane polygons, seams closed."""
    union = shapely.union_all([lane_polygon(lane) for lane in lanes])
    return union.buffer(_CLOSING, join_style="mitre").buffer(-_CLOSING, join_style="mitre")


def boundary_rings(surface, junctions: list[Polygon]) -> list[np.ndarray]:
    """(N, 2) closed rings of the drivable surface that are real road edges."""
    junction_tree = shapely.STRtree(junctions) if junctions else None
    rings = []
    polygons = getattr(surface, "geoms", [surface])
    for poly in sorted(polygons, key=lambda p: (p.bounds, p.area)):
        if not isinstance(poly, Polygon) or poly.is_empty:
            continue
        poly = orient(poly, 1.0)
        rings.append(np.asarray(poly.exterior.simplify(_SIMPLIFY).coords))
        for hole in poly.interiors:
            hole_poly = Polygon(hole)
            if hole_poly.area < _MIN_HOLE_AREA:
                continue
            if junction_tree is not None and len(junction_tree.query(hole_poly, predicate="within")):
                continue
            rings.append(np.asarray(hole.simplify(_SIMPLIFY).coords))
    return rings


def split_polyline(points: np.ndarray, max_length: float) -> list[np.ndarray]:
    """Cut a polyline into consecutive pieces of near-equal arc length <= ``max_length``."""
    line = LineString(points)
    n_pieces = max(1, int(np.ceil(line.length / max_length)))
    if n_pieces == 1:
        return [points]
    step = line.length / n_pieces
    cum = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(points, axis=0), axis=1))])
    pieces = []
    for k in range(n_pieces):
        a, b = k * step, (k + 1) * step
        inner = points[(cum > a) & (cum < b)]
        start = np.asarray(line.interpolate(a).coords[0])
        end = np.asarray(line.interpolate(b).coords[0])
        pieces.append(np.vstack([start, inner, end]))
    return pieces


def boundary_pieces(rings: list[np.ndarray]) -> list[np.ndarray]:
    """Cut rings into boundary pieces (module rule): equal pieces <= ``BOUNDARY_PIECE_LENGTH``,
    rings shorter than ``MIN_BOUNDARY_LENGTH`` dropped."""
    pieces = []
    for ring in rings:
        if len(ring) >= 2 and LineString(ring).length >= MIN_BOUNDARY_LENGTH:
            pieces.extend(split_polyline(ring, BOUNDARY_PIECE_LENGTH))
    return pieces


def boundary_areas(net, lanes: list[Lane]) -> list[Area]:
    """Road boundaries (open polylines) of the drivable surface, ids ``boundary_<k>``."""
    if not lanes:
        return []
    # z from the nearest centerline point, the centerlines sampled every Z_SAMPLE_STEP metres:
    # a straight SUMO lane has only its two end points, and their nearest-vertex z would turn a
    # constant grade into steps along the boundary
    centerline_points = np.vstack([densify_polyline(lane.centerline, Z_SAMPLE_STEP) for lane in lanes])
    z_tree = cKDTree(centerline_points[:, :2])
    areas = []
    for piece in boundary_pieces(boundary_rings(drivable_surface(lanes), junction_polygons(net))):
        _, nearest = z_tree.query(piece)
        points_world = np.column_stack([piece, centerline_points[nearest, 2]])
        areas.append(Area(id=f"boundary_{len(areas):04d}", category=AreaCategory.ROAD_BOUNDARY,
                          points=points_world))
    return areas

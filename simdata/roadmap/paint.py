"""The paint rules: which painted lines a road map has, where they lie, and how wide they are.

Road-map facts, not meshes: the renderer draws these lines (``simdata.render.world``) and the BEV
raster (``simdata.bev_raster``) rasterises the same widths, so both agree on every marking.
All geometry is world frame (SUMO network frame: x east, y north, z up), metres.
"""

from __future__ import annotations

from collections import Counter

import numpy as np
from scipy.spatial import cKDTree

from simdata.geometry import densify_polyline
from simdata.records import LanelineType, RoadMap

MARKING_WIDTH = 0.15
DASH_ON, DASH_OFF = 3.0, 6.0
DOUBLE_YELLOW_WIDTH, DOUBLE_YELLOW_GAP = 0.12, 0.12  # each line; gap between them (centred on the laneline)
OPPOSITE_MATCH_M = 0.5  # two left borders this close (mean distance), reversed, meet between opposite directions
EDGE_LINE_INSET = 0.1  # m: road-edge line centre inside the lane edge (half MARKING_WIDTH + 2.5 cm)
STOP_LINE_WIDTH = 0.4
#: the band drawn just outside a ROAD_BOUNDARY area polyline (the road boundary's footprint)
BOUNDARY_BAND_WIDTH = 0.3


def left_normals(points: np.ndarray) -> np.ndarray:
    """(N, 2) unit left normals at the vertices (averaged at joints).

    Args:
        points: (N, 2+) polyline, N >= 2.

    Returns:
        (N, 2) unit vectors.
    """
    d = np.diff(points[:, :2], axis=0)
    d /= np.maximum(np.linalg.norm(d, axis=1, keepdims=True), 1e-12)
    t = np.vstack([d[:1], d[:-1] + d[1:], d[-1:]])
    t /= np.maximum(np.linalg.norm(t, axis=1, keepdims=True), 1e-12)
    return np.stack([-t[:, 1], t[:, 0]], axis=1)


def dashes(points: np.ndarray, on: float = DASH_ON, off: float = DASH_OFF) -> list[np.ndarray]:
    """Pieces of a polyline: ``on`` metres drawn, ``off`` metres skipped, from its start."""
    pts = densify_polyline(points, 0.25)
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(pts, axis=0), axis=1))])
    keep = (s % (on + off)) < on
    out, start = [], None
    for k, flag in enumerate(keep):
        if flag and start is None:
            start = k
        if (not flag or k == len(keep) - 1) and start is not None:
            end = k if flag else k - 1
            if end > start:
                out.append(pts[start:end + 1])
            start = None
    return out


def _opposite_left_borders(lanes) -> set[int]:
    """Indices of lanes whose left border runs, for at least half its length, within
    ``OPPOSITE_MATCH_M`` of another edge's lane's left border heading the other way: the line
    between opposite directions."""
    pts, dirs, lane_of = [], [], []
    for k, lane in enumerate(lanes):
        p = densify_polyline(lane.left_laneline, 1.0)
        d = np.gradient(p[:, :2], axis=0)
        d /= np.maximum(np.linalg.norm(d, axis=1, keepdims=True), 1e-12)
        pts.append(p[:, :2])
        dirs.append(d)
        lane_of.append(np.full(len(p), k))
    out: set[int] = set()
    if len(lanes) < 2:
        return out
    P, D, O = np.concatenate(pts), np.concatenate(dirs), np.concatenate(lane_of)
    edges = np.array([lane.edge_id for lane in lanes])
    tree = cKDTree(P)
    for k in range(len(lanes)):
        mine = O == k
        hits = tree.query_ball_point(P[mine], OPPOSITE_MATCH_M)
        ok = [any(O[j] != k and edges[O[j]] != edges[k] and D[j] @ d < -0.5 for j in hs)
              for hs, d in zip(hits, D[mine])]
        if ok and np.mean(ok) >= 0.5:
            out.add(k)
    return out


def shift_along_normals(points: np.ndarray, d: float) -> np.ndarray:
    """The polyline moved ``d`` metres to its left along its unit vertex normals (``left_normals``; not
    mitred, unlike ``simdata.roadmap.polyline.offset_polyline``), z kept."""
    return points + np.column_stack([left_normals(points) * d, np.zeros(len(points))])


def _border_key(line: np.ndarray, decimals: int) -> tuple:
    """The laneline's end points, sorted and rounded: equal for the two lanes that share a border."""
    return tuple(np.round(np.sort(line[[0, -1], :2], axis=0).ravel(), decimals))


def marking_lines(roadmap: RoadMap) -> dict[str, list[np.ndarray]]:
    """World polylines of every painted marking, drawn once per shared border:

    * ``dashed_white``: dashed lanelines between same-direction lanes (pieces of ``DASH_ON`` m
      every ``DASH_ON + DASH_OFF`` m, phase from the laneline start), ``MARKING_WIDTH`` wide;
    * ``solid_white``: other solid lanelines, ``MARKING_WIDTH`` wide; a road-edge line (a laneline
      no other lane shares) is painted ``EDGE_LINE_INSET`` inside its lane, so the whole line lies on
      the asphalt beside the boundary band instead of half under it (the annotation keeps the lane edge);
    * ``double_yellow``: borders between opposite directions, two ``DOUBLE_YELLOW_WIDTH`` lines
      ``DOUBLE_YELLOW_GAP`` apart, centred on the border (each returned polyline is one line).
    None inside junctions.
    """
    lanes = [lane for lane in roadmap.lanes if not lane.is_intersection_or_connector]
    opposite = _opposite_left_borders(lanes)
    out = {"dashed_white": [], "solid_white": [], "double_yellow": []}
    seen = set()
    shared = Counter(_border_key(line, 1) for lane in lanes for line in (lane.left_laneline, lane.right_laneline))
    for k, lane in enumerate(lanes):
        for side, line, kind in (("left", lane.left_laneline, lane.left_type),
                                 ("right", lane.right_laneline, lane.right_type)):
            if side == "left" and k in opposite:
                key = _border_key(line, 0) + (-1,)
                if key in seen:
                    continue
                seen.add(key)
                d = 0.5 * (DOUBLE_YELLOW_GAP + DOUBLE_YELLOW_WIDTH)
                dense = densify_polyline(line)
                out["double_yellow"] += [shift_along_normals(dense, d), shift_along_normals(dense, -d)]
                continue
            if kind == LanelineType.NONE:
                continue
            key = _border_key(line, 1) + (int(kind),)
            if key in seen:  # a border shared by two lanes is drawn once
                continue
            seen.add(key)
            if kind == LanelineType.SOLID:
                edge = shared[key[:-1]] < 2
                inset = (EDGE_LINE_INSET if side == "right" else -EDGE_LINE_INSET) if edge else 0.0
                out["solid_white"].append(shift_along_normals(densify_polyline(line), inset))
            else:
                out["dashed_white"] += dashes(line)
    return out

"""One frame's OpenLane-V2 annotation, in the ego frame, from the static road map and an ego state.

Conventions:
    * **Lane instances.** The centerline block is drawn from ``RoadMap.centerline_layer``, the
      lane-segment block from ``RoadMap.segment_layer`` (:mod:`simdata.roadmap.instances`: chains
      of 1-to-1 continuations merged; a lane-segment instance also ends where a laneline type
      changes). A missing layer is SUMO's own lanes (``RoadMap.lanes``).
    * **Clipping.** Every lane centerline is clipped exactly at the BEV range (see
      :func:`simdata.geometry.clip_polyline_to_rect`); a lane that leaves and re-enters
      becomes several lanes ("pieces"), in driving order. Centerlines are resampled to 201
      points (centerline benchmark) and 10 points (lane-segment benchmark).
    * **Lanelines** of a lane segment are taken at the same *fraction* of arc length as the
      centerline piece (piece ``[s0, s1]`` on a centerline of length ``L`` keeps
      ``[s0/L, s1/L]`` of each laneline), extended by the lane width at ends the boundary cut,
      and clipped exactly at the range boundary like the centerline; then resampled to 10
      points. Every laneline point lies inside the range.
    * **Slivers.** A lane or road-boundary piece cut by the boundary and shorter than
      ``MIN_CLIPPED_PIECE_M``, and a cut crossing smaller than ``MIN_CLIPPED_AREA_M2``, are
      dropped; an element wholly inside the range is kept whatever its size.
    * **Topology.** A road-map edge ``i -> j`` survives between the piece holding the end of
      ``i`` and the piece holding the start of ``j``, only when both exist (the connection
      point is inside the range). ``topology_lsls`` is the same rule on the lane-segment layer
      (equal to ``topology_lclc`` when both blocks have the same instances). A piece links to a
      kept traffic element when any of its instance's member lanes is in ``te.lane_ids``.
    * **Traffic elements** (CAM_FRONT only) are kept when all four panel corners are more
      than 0.5 m in front of the camera, the panel faces the camera within 60 degrees
      (``normal . unit(camera - centre) >= 0.5``; a light seen edge-on addresses cross traffic), its centre is within 80 m of the camera, and its
      projected box meets the image; the box is clipped to the image and dropped when a side
      is under 4 px. Occlusion is not modelled. Lights take their colour from the frame's TLS
      state via :func:`simdata.roadmap.light_attribute`.
    * **Ids** are decimal strings of a 63-bit BLAKE2b hash of ``"<kind>:<source id>:<piece>"``
      (kind ``lane``, ``te``, ``area``, ``stop``): deterministic, independent of list order,
      and checked unique within the frame. An instance's piece has the same id in both blocks.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass

import numpy as np

from simdata.bev_raster import X_RANGE, Y_RANGE
from simdata.geometry import (
    Piece,
    clip_polygon_to_rect,
    clip_polyline_to_rect,
    inverse_se3,
    polyline_length,
    resample_polyline,
    slice_polyline,
    transform_points,
)
from simdata.records import AreaCategory, EgoFrame, LaneLayer, RoadMap, TECategory, TrafficElement
from simdata.rig import Camera, Rig
from simdata.roadmap import lane_layers, light_attribute

CENTERLINE_POINTS = 201
LANE_SEGMENT_POINTS = 10
AREA_POINTS = 20
TE_MIN_DEPTH = 0.5
TE_MAX_DISTANCE = 80.0
#: a panel is kept only when the camera is within 60 degrees of its facing direction
TE_MIN_FACING_COS = 0.5
TE_MIN_BOX_PX = 4.0
#: metres: a lane piece cut by the range boundary and shorter than this is dropped (a sliver at the
#: edge of the view carries no structure); whole lanes are always kept
MIN_CLIPPED_PIECE_M = 1.0
#: a rendered traffic element less visible than this in CAM_FRONT is dropped
MIN_TE_VISIBLE = 0.2
#: square metres: the same for a crossing polygon cut by the boundary
MIN_CLIPPED_AREA_M2 = 0.5


@dataclass(frozen=True)
class FrameAnnotation:
    """The two ``annotation`` blocks of a frame (numpy arrays; the writer converts them).

    Attributes:
        centerline: ``annotation`` of ``info/{ts}.json``: ``lane_centerline``,
            ``traffic_element``, ``topology_lclc``, ``topology_lcte``.
        lanesegment: ``annotation`` of ``info/{ts}-ls.json``: ``lane_segment``, ``area``,
            ``traffic_element``, ``topology_lsls``, ``topology_lste``, ``stop_line``.
    """

    centerline: dict
    lanesegment: dict


def stable_id(kind: str, source_id: str, piece: int = 0) -> str:
    """Deterministic decimal-string id of one annotated element."""
    digest = hashlib.blake2b(f"{kind}:{source_id}:{piece}".encode(), digest_size=8).digest()
    return str(int.from_bytes(digest, "big") >> 1)


@dataclass(frozen=True)
class _LanePiece:
    lane_index: int
    piece_index: int
    piece: Piece


def _clip_lanes(layer: LaneLayer, ego_SE3_world, x_range, y_range):
    pieces = []
    if not layer.lanes:
        return pieces, []
    sizes = [len(lane.centerline) for lane in layer.lanes]
    stacked = transform_points(ego_SE3_world, np.concatenate([lane.centerline for lane in layer.lanes]))
    centerlines_ego = np.split(stacked, np.cumsum(sizes)[:-1])
    for i, centerline_ego in enumerate(centerlines_ego):
        for k, piece in enumerate(clip_polyline_to_rect(centerline_ego, x_range, y_range)):
            whole = piece.starts_at_start and piece.ends_at_end
            if whole or piece.s_range[1] - piece.s_range[0] >= MIN_CLIPPED_PIECE_M:
                pieces.append(_LanePiece(i, k, piece))
    return pieces, centerlines_ego


def _lane_topology(layer: LaneLayer, pieces: list[_LanePiece]) -> np.ndarray:
    start_of, end_of = {}, {}
    for p, lp in enumerate(pieces):
        if lp.piece.starts_at_start:
            start_of[lp.lane_index] = p
        if lp.piece.ends_at_end:
            end_of[lp.lane_index] = p
    topo = np.zeros((len(pieces), len(pieces)), dtype=np.int8)
    for i, j in layer.edges:
        if i in end_of and j in start_of:
            topo[end_of[i], start_of[j]] = 1
    return topo


def project_traffic_element(te: TrafficElement, ego_SE3_world: np.ndarray, cam: Camera) -> np.ndarray | None:
    """The clipped 2-D box of a panel in ``cam``, or ``None`` when it is not kept.

    Args:
        te: the traffic element (world frame).
        ego_SE3_world: world -> ego.
        cam: the camera (CAM_FRONT for OpenLane-V2).

    Returns:
        ``[[u_min, v_min], [u_max, v_max]]`` in pixels, or ``None``.

    Shape:
        - output: :math:`(2, 2)`
    """
    corners_ego = transform_points(ego_SE3_world, te.corners())
    uv, depth = cam.project(corners_ego)
    if not np.all(depth > TE_MIN_DEPTH):
        return None
    centre_ego = transform_points(ego_SE3_world, te.center[None])[0]
    normal_ego = ego_SE3_world[:3, :3] @ te.normal
    to_camera = cam.position_ego - centre_ego
    distance = float(np.linalg.norm(to_camera))
    if distance > TE_MAX_DISTANCE or normal_ego @ to_camera < TE_MIN_FACING_COS * distance:
        return None  # too far, or seen from behind / edge-on (it addresses other traffic)
    lo = np.maximum(uv.min(axis=0), 0.0)
    hi = np.minimum(uv.max(axis=0), [cam.width, cam.height])
    if np.any(hi - lo < TE_MIN_BOX_PX):
        return None  # outside the image, or too small once clipped
    return np.stack([lo, hi])


def _traffic_elements(roadmap: RoadMap, ego: EgoFrame, ego_SE3_world, cam: Camera, visibility=None):
    kept, entries = [], []
    if not roadmap.traffic_elements:
        return kept, entries
    # cheap pre-cull on the panel centres; the exact rules are in project_traffic_element
    centres_ego = transform_points(ego_SE3_world, np.stack([te.center for te in roadmap.traffic_elements]))
    near = np.linalg.norm(centres_ego - cam.position_ego, axis=1) <= TE_MAX_DISTANCE
    for te, is_near in zip(roadmap.traffic_elements, near, strict=True):
        if not is_near:
            continue
        box = project_traffic_element(te, ego_SE3_world, cam)
        if box is None:
            continue
        if visibility is not None and visibility.get(te.id, 0.0) < MIN_TE_VISIBLE:
            continue  # occluded in the rendered CAM_FRONT (e.g. behind a vehicle)
        if te.category == TECategory.TRAFFIC_LIGHT:
            attribute = light_attribute(te, ego.tls_states.get(te.tls_id, ""))
        else:
            attribute = te.attribute
        kept.append(te)
        entries.append({"id": stable_id("te", te.id), "category": int(te.category),
                        "attribute": int(attribute), "points": box})
    return kept, entries


def _lane_block(layer: LaneLayer, kept: list[TrafficElement], ego_SE3_world, x_range, y_range):
    """(pieces, centerlines in ego, ids, lane-lane topology, lane-TE topology) of one layer."""
    pieces, centerlines_ego = _clip_lanes(layer, ego_SE3_world, x_range, y_range)
    ids = [stable_id("lane", layer.lanes[lp.lane_index].id, lp.piece_index) for lp in pieces]
    return pieces, centerlines_ego, ids, _lane_topology(layer, pieces), _lane_te_topology(layer, pieces, kept)


def _lane_te_topology(layer: LaneLayer, pieces: list[_LanePiece], kept: list[TrafficElement]) -> np.ndarray:
    topo = np.zeros((len(pieces), len(kept)), dtype=np.int8)
    for t, te in enumerate(kept):
        linked = set(te.lane_ids)
        for p, lp in enumerate(pieces):
            if not linked.isdisjoint(layer.members[lp.lane_index]):
                topo[p, t] = 1
    return topo


def _laneline_part(laneline_ego: np.ndarray, piece: Piece, centerline_length: float, width: float,
                   x_range, y_range) -> np.ndarray:
    """The part of a laneline alongside a centerline piece, clipped exactly at the range boundary.

    The part is taken at the piece's arc-length fraction; where the piece was cut by the boundary
    it is first extended by ``width`` (a laneline crossing the boundary obliquely reaches it up to
    ``width / 2 * tan(angle)`` away from the centerline's cut) and then clipped to the range, so
    both cut ends lie on the boundary. The longest clipped part is kept; a laneline entirely outside
    (a centerline running along the boundary) is clamped onto it.
    """
    total = polyline_length(laneline_ego)
    s0, s1 = piece.s_range
    f0, f1 = (s0 / centerline_length, s1 / centerline_length) if centerline_length > 0 else (0.0, 1.0)
    a = f0 * total - (0.0 if piece.starts_at_start else width)
    b = f1 * total + (0.0 if piece.ends_at_end else width)
    part = slice_polyline(laneline_ego, max(a, 0.0), min(b, total))
    clipped = clip_polyline_to_rect(part, x_range, y_range)
    if clipped:
        part = max(clipped, key=lambda c: c.s_range[1] - c.s_range[0]).points
    else:
        part = part.copy()
        part[:, 0] = np.clip(part[:, 0], *x_range)
        part[:, 1] = np.clip(part[:, 1], *y_range)
    return resample_polyline(part, LANE_SEGMENT_POINTS)


def _lane_segments(layer: LaneLayer, pieces, centerlines_ego, ids, ego_SE3_world, x_range, y_range) -> list[dict]:
    out = []
    for lp, lane_id in zip(pieces, ids, strict=True):
        lane = layer.lanes[lp.lane_index]
        length = polyline_length(centerlines_ego[lp.lane_index])
        left, right = (transform_points(ego_SE3_world, line) for line in (lane.left_laneline, lane.right_laneline))
        out.append({
            "id": lane_id,
            "centerline": resample_polyline(lp.piece.points, LANE_SEGMENT_POINTS),
            "left_laneline": _laneline_part(left, lp.piece, length, lane.width, x_range, y_range),
            "left_laneline_type": int(lane.left_type),
            "right_laneline": _laneline_part(right, lp.piece, length, lane.width, x_range, y_range),
            "right_laneline_type": int(lane.right_type),
            "is_intersection_or_connector": bool(lane.is_intersection_or_connector),
        })
    return out


def _ring_area(ring: np.ndarray) -> float:
    x, y = ring[:, 0], ring[:, 1]
    return 0.5 * abs(float(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1))))


def _areas(roadmap: RoadMap, ego_SE3_world, x_range, y_range) -> list[dict]:
    out = []
    for area in roadmap.areas:
        points_ego = transform_points(ego_SE3_world, area.points)
        if area.category == AreaCategory.PEDESTRIAN_CROSSING:
            parts = [ring for ring in clip_polygon_to_rect(points_ego, x_range, y_range)
                     if _ring_area(ring) >= MIN_CLIPPED_AREA_M2]
        else:
            parts = [p.points for p in clip_polyline_to_rect(points_ego, x_range, y_range)
                     if (p.starts_at_start and p.ends_at_end) or p.s_range[1] - p.s_range[0] >= MIN_CLIPPED_PIECE_M]
        for k, part in enumerate(parts):
            out.append({"id": stable_id("area", area.id, k), "category": int(area.category),
                        "points": resample_polyline(part, AREA_POINTS)})
    return out


def _stop_lines(roadmap: RoadMap, ego_SE3_world, x_range, y_range) -> list[dict]:
    out = []
    for stop in roadmap.stop_lines:
        points_ego = transform_points(ego_SE3_world, stop.points)
        for k, piece in enumerate(clip_polyline_to_rect(points_ego, x_range, y_range)):
            out.append({"id": stable_id("stop", stop.id, k), "points": resample_polyline(piece.points, 2)})
    return out


def _check_unique(*groups: list[dict]) -> None:
    ids = [entry["id"] for group in groups for entry in group]
    if len(set(ids)) != len(ids):
        raise RuntimeError("annotate: id collision within a frame")


def annotate(roadmap: RoadMap, ego: EgoFrame, rig: Rig, *, x_range=X_RANGE,
             y_range=Y_RANGE, visibility: dict[str, float] | None = None) -> FrameAnnotation:
    """Both OpenLane-V2 annotation blocks of one frame.

    Args:
        roadmap: static world-frame ground truth.
        ego: the ego state (pose, TLS states) at this frame.
        rig: the camera rig; traffic elements are boxed in its CAM_FRONT.
        x_range: BEV range along ego x, metres.
        y_range: BEV range along ego y, metres.
        visibility: when the frame was rendered, the visible fraction of each world traffic
            element's panel in CAM_FRONT (from the label buffer); elements under
            ``MIN_TE_VISIBLE`` (or absent) are dropped. ``None`` keeps every element in view.

    Returns:
        the annotation (see the module docstring for the conventions).

    Shape:
        - lane_centerline points: :math:`(201, 3)`; lane_segment lines: :math:`(10, 3)`
        - area points: :math:`(20, 3)`; stop_line points: :math:`(2, 3)`
        - traffic_element points: :math:`(2, 2)`
        - topology_lclc / lsls: :math:`(n, n)`; topology_lcte / lste: :math:`(n, k)`, int8
    """
    world_SE3_ego = np.asarray(ego.world_SE3_ego, dtype=np.float64)
    if world_SE3_ego.shape != (4, 4):
        raise ValueError(f"annotate: expected world_SE3_ego (4, 4), got {world_SE3_ego.shape}")
    ego_SE3_world = inverse_se3(world_SE3_ego)

    kept, te_entries = _traffic_elements(roadmap, ego, ego_SE3_world, rig.front, visibility)
    cl_layer, ls_layer = lane_layers(roadmap)
    pieces, centerlines_ego, ids, lclc, lcte = _lane_block(cl_layer, kept, ego_SE3_world, x_range, y_range)
    if ls_layer is cl_layer:
        ls_pieces, ls_centerlines_ego, ls_ids, lsls, lste = pieces, centerlines_ego, ids, lclc.copy(), lcte.copy()
    else:
        ls_pieces, ls_centerlines_ego, ls_ids, lsls, lste = _lane_block(ls_layer, kept, ego_SE3_world,
                                                                        x_range, y_range)

    centerlines = [{"id": lane_id, "points": resample_polyline(lp.piece.points, CENTERLINE_POINTS),
                    "is_intersection_or_connector": bool(cl_layer.lanes[lp.lane_index].is_intersection_or_connector)}
                   for lp, lane_id in zip(pieces, ids, strict=True)]
    segments = _lane_segments(ls_layer, ls_pieces, ls_centerlines_ego, ls_ids, ego_SE3_world, x_range, y_range)
    areas = _areas(roadmap, ego_SE3_world, x_range, y_range)
    stops = _stop_lines(roadmap, ego_SE3_world, x_range, y_range)
    _check_unique(centerlines, te_entries, areas, stops)
    if ls_layer is not cl_layer:
        _check_unique(segments, te_entries, areas, stops)

    centerline_block = {"lane_centerline": centerlines, "traffic_element": te_entries,
                        "topology_lclc": lclc, "topology_lcte": lcte}
    lanesegment_block = {"lane_segment": segments, "area": areas,
                         "traffic_element": [dict(te) for te in te_entries],
                         "topology_lsls": lsls, "topology_lste": lste, "stop_line": stops}
    return FrameAnnotation(centerline=centerline_block, lanesegment=lanesegment_block)

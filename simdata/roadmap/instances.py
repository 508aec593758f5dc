"""Lane instances as OpenLane-V2 draws them: chains of 1-to-1 continuations become one lane.

SUMO cuts a lane wherever its network has a node, and every node has internal lanes: a lane
drop, an edge split, a curve's tangent point all cut every lane that crosses them, though
nothing changes on the road. OpenLane-V2 draws a centerline instance from one topological event
to the next (docs/roadmap.md, "Lane instances"). The rule here:

* The link ``a -> b`` of the successor graph is a **continuation** when ``b`` is ``a``'s only
  successor, ``a`` is ``b``'s only predecessor, and both are road or both are connectors (the
  latter are the two halves of one SUMO connection split at an internal junction point, as
  left turns are). Road and connector never merge: an instance ends at an intersection's border.
* A **centerline instance** is a maximal chain of continuations. It ends only at a fork, a merge,
  an intersection border and a dead end (and, per frame, at the crop).
* A **lane-segment instance** also ends where the left or the right laneline type changes
  (the lane-segment benchmark keeps one type per side), so a centerline instance is one or more
  lane-segment instances.
* A loop made only of continuations (no fork or merge anywhere on it) is cut once, at the start of
  its lane with the smallest id.
* A **road lane-segment instance is also cut where its 10-point lines could not follow it**
  (``fit_parts``): the lane-segment format keeps 10 points per line (the devkit's collector
  resamples them evenly), so a 100 m lane that shifts sideways or bends is cut, greedily from its
  start, into the longest parts whose evenly resampled 10-point centerline and lanelines stay
  within ``SEGMENT_FIT_TOL`` of the lane. A straight lane is never cut; connectors are not cut
  (one movement through an intersection stays one segment).

Merged geometry is the members' polylines joined end to start (``joint_normals`` makes borders meet
at every continuation, so the join adds no step). A merged instance takes its first member's width,
speed, edge id and laneline types; its id is the member ids joined by ``+`` (a lone lane keeps its
own). Chains are ordered by their first member's id, so the output is deterministic.
"""

from __future__ import annotations

import numpy as np

from simdata.geometry import (
    dedupe_polyline,
    densify_polyline,
    distance_to_polyline,
    polyline_length,
    resample_polyline,
    slice_polyline,
)
from simdata.records import Lane, LaneLayer, RoadMap

#: metres: a member starting this close to where the previous one ends continues it without a step
JOIN_TOL = 0.01
LANE_INSTANCE_RULES = ("merged", "sumo")
#: points per line of the lane-segment format
SEGMENT_POINTS = 10
#: metres: the farthest a road lane segment's 10-point lines may lie from the lane (``fit_parts``)
SEGMENT_FIT_TOL = 0.2
#: metres: the resolution of the cut positions ``fit_parts`` searches
FIT_STEP = 1.0
#: metres: spacing of the samples at which the fit is measured
FIT_SAMPLE = 0.5
#: cos of the largest turn (about 2 degrees) within 2 m of a cut that counts as straight
STRAIGHT_COS = 0.9994


def _degrees(n: int, edges) -> tuple[list[list[int]], list[list[int]]]:
    succ: list[list[int]] = [[] for _ in range(n)]
    pred: list[list[int]] = [[] for _ in range(n)]
    for i, j in edges:
        if i != j:
            succ[i].append(j)
            pred[j].append(i)
    return succ, pred


def continuations(lanes: tuple[Lane, ...], edges, split_on_type: bool = False) -> dict[int, int]:
    """``{a: b}`` for every continuation ``a -> b`` (module rule) among ``lanes`` linked by ``edges``.

    ``split_on_type``: a link across which the left or right laneline type changes is not one.
    """
    succ, pred = _degrees(len(lanes), edges)
    out = {}
    for a, nexts in enumerate(succ):
        if len(nexts) != 1:
            continue
        b = nexts[0]
        la, lb = lanes[a], lanes[b]
        if len(pred[b]) != 1 or la.is_intersection_or_connector != lb.is_intersection_or_connector:
            continue
        if split_on_type and (la.left_type, la.right_type) != (lb.left_type, lb.right_type):
            continue
        out[a] = b
    return out


def chains(lanes: tuple[Lane, ...], nxt: dict[int, int]) -> list[tuple[int, ...]]:
    """Every lane index in exactly one chain of continuations, in driving order, chains sorted by
    their first lane's id (loops cut at their smallest id)."""
    prev = {b: a for a, b in nxt.items()}
    order = sorted(range(len(lanes)), key=lambda k: lanes[k].id)
    seen: set[int] = set()
    out = []
    for heads_only in (True, False):  # chains with a head first, then what is left: loops
        for k in order:
            if k in seen or (heads_only and k in prev):
                continue
            chain = [k]
            seen.add(k)
            while chain[-1] in nxt and nxt[chain[-1]] not in seen:
                chain.append(nxt[chain[-1]])
                seen.add(chain[-1])
            out.append(tuple(chain))
    return sorted(out, key=lambda c: lanes[c[0]].id)


def join_polylines(parts: list[np.ndarray]) -> np.ndarray:
    """(N, 3) polylines joined end to start; a start within ``JOIN_TOL`` of the previous end is dropped.

    Args:
        parts: the members' (N_k, 3) polylines, in driving order.

    Returns:
        the joined polyline without repeated points.

    Shape:
        - output: :math:`(N, 3)`
    """
    out = [np.asarray(parts[0], dtype=np.float64)]
    for part in parts[1:]:
        part = np.asarray(part, dtype=np.float64)
        if np.linalg.norm(part[0, :2] - out[-1][-1, :2]) < JOIN_TOL:
            part = part[1:]
        out.append(part)
    return dedupe_polyline(np.concatenate(out), tol=1e-6, xy_only=True)


def merge_lanes(members: list[Lane]) -> Lane:
    """One ``Lane`` for a chain of continuing lanes (a lone lane is returned as it is)."""
    if len(members) == 1:
        return members[0]
    first = members[0]
    return Lane(
        id="+".join(lane.id for lane in members),
        centerline=join_polylines([lane.centerline for lane in members]),
        left_laneline=join_polylines([lane.left_laneline for lane in members]),
        right_laneline=join_polylines([lane.right_laneline for lane in members]),
        left_type=first.left_type,
        right_type=first.right_type,
        is_intersection_or_connector=first.is_intersection_or_connector,
        width=first.width,
        speed=first.speed,
        edge_id=first.edge_id,
    )


def build_layer(lanes: tuple[Lane, ...], edges, split_on_type: bool = False) -> LaneLayer:
    """The merged instances of ``lanes`` and their successor edges (module rule).

    Every edge of ``edges`` that is not a continuation joins the last member of one instance to
    the first member of another, and becomes an edge between the two; self-loops are dropped.
    """
    groups = chains(lanes, continuations(lanes, edges, split_on_type))
    first_of, last_of = {}, {}
    for k, chain in enumerate(groups):
        first_of[chain[0]] = k
        last_of[chain[-1]] = k
    pairs = {(last_of[i], first_of[j]) for i, j in edges if i in last_of and j in first_of}
    return LaneLayer(
        lanes=tuple(merge_lanes([lanes[i] for i in chain]) for chain in groups),
        edges=tuple(sorted((i, j) for i, j in pairs if i != j)),
        members=tuple(tuple(lanes[i].id for i in chain) for chain in groups),
    )


def fit_error(line: np.ndarray, n: int = SEGMENT_POINTS) -> float:
    """Metres: the farthest point of ``line`` from its ``n``-point even resampling (the vertices of
    the resampling lie on the line, so this is their Hausdorff distance).

    Shape:
        - line: :math:`(N, 3)`
    """
    line = np.asarray(line, dtype=np.float64)
    if polyline_length(line) == 0.0:
        return 0.0
    return float(distance_to_polyline(densify_polyline(line, FIT_SAMPLE), resample_polyline(line, n)).max())


def _arc_at(line: np.ndarray, point: np.ndarray) -> float:
    """Arc length along ``line`` (M, 3) of its point nearest to ``point`` (3,)."""
    a, ab = line[:-1], np.diff(line, axis=0)
    sq = np.maximum(np.einsum("mk,mk->m", ab, ab), 1e-12)
    t = np.clip(np.einsum("mk,mk->m", point - a, ab) / sq, 0.0, 1.0)
    k = int(np.argmin(np.linalg.norm(a + t[:, None] * ab - point, axis=1)))
    return float(np.concatenate([[0.0], np.cumsum(np.sqrt(sq))])[k] + t[k] * np.sqrt(sq[k]))


def _cut_lane(lane: Lane, cuts: list[float]) -> list[Lane]:
    """``lane`` cut at the centerline arc lengths ``cuts`` (increasing, inside); each laneline is cut at
    its point nearest to the centerline's cut point. Parts are ids ``<id>#<k>``."""
    c = lane.centerline
    total = polyline_length(c)
    bounds = [0.0, *cuts, total]
    points = [slice_polyline(c, s, s)[0] for s in cuts]
    sides = []
    for line in (lane.left_laneline, lane.right_laneline):
        at = [0.0]
        for p in points:
            at.append(max(at[-1], _arc_at(line, p)))
        at.append(polyline_length(line))
        sides.append([slice_polyline(line, at[k], at[k + 1]) for k in range(len(bounds) - 1)])
    return [Lane(id=f"{lane.id}#{k}", centerline=slice_polyline(c, bounds[k], bounds[k + 1]),
                 left_laneline=sides[0][k], right_laneline=sides[1][k], left_type=lane.left_type,
                 right_type=lane.right_type, is_intersection_or_connector=lane.is_intersection_or_connector,
                 width=lane.width, speed=lane.speed, edge_id=lane.edge_id)
            for k in range(len(bounds) - 1)]


def fit_cuts(lane: Lane, tol: float = SEGMENT_FIT_TOL, n: int = SEGMENT_POINTS) -> list[float]:
    """Centerline arc lengths where ``fit_parts`` cuts ``lane``: from each part's start, the longest
    length (to ``FIT_STEP``, by bisection) whose ``n``-point lines all stay within ``tol``."""
    total = polyline_length(lane.centerline)

    def fits(s0: float, s1: float) -> bool:
        part = _cut_lane(lane, [s for s in (s0, s1) if 0.0 < s < total])[1 if s0 > 0.0 else 0]
        return max(fit_error(x, n) for x in (part.centerline, part.left_laneline, part.right_laneline)) <= tol

    cuts, start = [], 0.0
    while total - start > FIT_STEP and not fits(start, total):
        lo, hi = 1, int(np.ceil((total - start) / FIT_STEP))  # lengths in steps: lo is taken even if it fails
        while hi - lo > 1:
            mid = (lo + hi) // 2
            lo, hi = (mid, hi) if fits(start, start + mid * FIT_STEP) else (lo, mid)
        # a cut where the lane runs straight, so both lanelines are cut square to it (at a bend the
        # inner and the outer line of two neighbouring lanes would end apart)
        lo = next((k for k in range(lo, max(1, lo // 2) - 1, -1) if _straight_at(lane.centerline, start + k * FIT_STEP)), lo)
        start += lo * FIT_STEP
        cuts.append(start)
    return cuts


def _straight_at(line: np.ndarray, s: float, reach: float = 2.0 * FIT_STEP, cos_max: float = STRAIGHT_COS) -> bool:
    """Whether ``line`` turns by less than ``arccos(cos_max)`` between ``s - reach`` and ``s + reach``."""
    a, b, c = (slice_polyline(line, t, t)[0] for t in (s - reach, s, s + reach))
    u, v = b - a, c - b
    norm = np.linalg.norm(u) * np.linalg.norm(v)
    return bool(norm > 0 and float(u @ v) / norm >= cos_max)


def fit_parts(layer: LaneLayer, source: tuple[Lane, ...], tol: float = SEGMENT_FIT_TOL) -> LaneLayer:
    """``layer`` (built from the lanes ``source``) with every road instance cut where its 10-point
    lines would stray more than ``tol`` (module rule); a part keeps the members it overlaps,
    consecutive parts are linked, and the layer's edges move to the first and last parts."""
    length_of = {lane.id: polyline_length(lane.centerline) for lane in source}
    lanes, members, first, last, edges = [], [], {}, {}, []
    for k, (lane, names) in enumerate(zip(layer.lanes, layer.members, strict=True)):
        cuts = [] if lane.is_intersection_or_connector else fit_cuts(lane, tol)
        if not cuts:
            first[k] = last[k] = len(lanes)
            lanes.append(lane)
            members.append(names)
            continue
        # the members' arc-length ranges along the joined centerline
        ends = np.cumsum([0.0, *(length_of[name] for name in names)])
        bounds = [0.0, *cuts, polyline_length(lane.centerline)]
        first[k] = len(lanes)
        for p, part in enumerate(_cut_lane(lane, cuts)):
            if p:
                edges.append((len(lanes) - 1, len(lanes)))
            lanes.append(part)
            members.append(tuple(name for m, name in enumerate(names)
                                 if min(ends[m + 1], bounds[p + 1]) - max(ends[m], bounds[p]) > 1e-6) or names)
        last[k] = len(lanes) - 1
    edges += [(last[i], first[j]) for i, j in layer.edges]
    return LaneLayer(lanes=tuple(lanes), edges=tuple(sorted(set(edges))), members=tuple(members))


def merged_layers(lanes: tuple[Lane, ...], edges) -> tuple[LaneLayer, LaneLayer]:
    """(centerline layer, lane-segment layer); the same object when the lane-segment instances are the
    centerline instances (no laneline type changes on a chain, no ``fit_parts`` cut)."""
    centerlines = build_layer(lanes, edges)
    segments = fit_parts(build_layer(lanes, edges, split_on_type=True), lanes)
    same = [x.id for x in segments.lanes] == [x.id for x in centerlines.lanes]
    return centerlines, (centerlines if same else segments)


def sumo_layer(roadmap: RoadMap) -> LaneLayer:
    """One instance per lane of ``roadmap.lanes``: SUMO's own pieces."""
    return LaneLayer(roadmap.lanes, roadmap.lane_edges, tuple((lane.id,) for lane in roadmap.lanes))


def lane_layers(roadmap: RoadMap) -> tuple[LaneLayer, LaneLayer]:
    """(centerline layer, lane-segment layer) of a road map; a missing layer is SUMO's pieces (the same
    object for both blocks when both are missing)."""
    sumo = sumo_layer(roadmap) if roadmap.centerline_layer is None or roadmap.segment_layer is None else None
    return roadmap.centerline_layer or sumo, roadmap.segment_layer or sumo

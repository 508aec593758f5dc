"""Open-road families: ``straight`` (optionally with a lane drop) and ``curve`` (arc or S-bend)."""

from __future__ import annotations

import math

from simdata.config import CurveLayout, SegmentParams, StraightLayout
from simdata.network.ground import Ground, walk
from simdata.network.plainxml import Connection, Crossing, PlainNetwork

MIN_CURVE_ROAD = 260.0  # m: a 20-frame drive (~150 m) plus the 51.2 m view, with margin


def straight(params: SegmentParams) -> PlainNetwork:
    """Two straight halves of ``road.length`` each along +x; with a lane drop the first half has
    one lane more (the leftmost lane ends at the middle node). A mid-block crosswalk sits at the
    middle node when crosswalks are on."""
    layout: StraightLayout = params.layout
    g, n, length = Ground(params.road), params.road.lanes, params.road.length
    a, m, b = g.node("A", 0.0, 0.0), g.node("M", length, 0.0), g.node("B", 2 * length, 0.0)
    walk_w = g.sidewalk
    am, ma = g.two_way("AM", "MA", a, m, sidewalk=walk_w)
    mb, bm = g.two_way("MB", "BM", m, b, sidewalk=walk_w)
    cons: tuple[Connection, ...] = ()
    if layout.lane_drop:  # the extra leftmost lane merges into the leftmost remaining lane
        am = g.edge("AM", a, m, lanes=n + 1, sidewalk=walk_w)
        cons = (*(Connection("AM", "MB", j, j) for j in range(n)), Connection("AM", "MB", n, n - 1))
    crossings = (Crossing("M", ("AM", "MA")),) if walk_w else ()
    return PlainNetwork((a, m, b), (am, ma, mb, bm), cons, crossings)


def curve(params: SegmentParams) -> PlainNetwork:
    """A straight lead-in, one arc (or two opposite arcs: an S-bend), and a straight lead-out,
    split at the middle node ``M`` so a route has two edges. Lead-in and lead-out are
    ``road.length / 2`` each, stretched so the whole road is at least ``MIN_CURVE_ROAD`` m."""
    layout: CurveLayout = params.layout
    g = Ground(params.road)
    turn = math.radians(layout.angle) * (1 if layout.left else -1)
    arcs = [(layout.radius * abs(turn), turn)]
    if layout.s_bend:
        arcs.append((layout.radius * abs(turn), -turn))
    lead = max(0.5 * params.road.length, 0.5 * (MIN_CURVE_ROAD - sum(length for length, _ in arcs)))
    points = walk((0.0, 0.0), 0.0, [(lead, 0.0), *arcs, (lead, 0.0)])
    mid = len(points) // 2
    a, m, b = g.node("A", *points[0]), g.node("M", *points[mid]), g.node("B", *points[-1])
    return PlainNetwork((a, m, b), (*g.two_way("AM", "MA", a, m, points[:mid + 1]),
                                    *g.two_way("MB", "BM", m, b, points[mid:])))

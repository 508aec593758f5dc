"""Open-road families: ``straight`` (optionally with a lane drop) and ``curve`` (arc or S-bend)."""

from __future__ import annotations

import math

from simdata.config import CurveLayout, SegmentParams, StraightLayout
from simdata.network.ground import Ground, walk
from simdata.network.plainxml import Connection, Crossing, PlainNetwork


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
    """A straight lead-in, one arc (or two opposite arcs: an S-bend), and a straight lead-out."""
    layout: CurveLayout = params.layout
    g, length = Ground(params.road), params.road.length
    turn = math.radians(layout.angle) * (1 if layout.left else -1)
    arc_len = layout.radius * abs(turn)
    legs = [(0.5 * length, 0.0), (arc_len, turn)]
    if layout.s_bend:
        legs.append((arc_len, -turn))
    legs.append((0.5 * length, 0.0))
    points = walk((0.0, 0.0), 0.0, legs)
    a, b = g.node("A", *points[0]), g.node("B", *points[-1])
    return PlainNetwork((a, b), g.two_way("AB", "BA", a, b, points))

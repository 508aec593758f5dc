"""Motorway families: ``highway_merge`` (on-ramp) and ``fork`` (off-ramp or lane split).

The main carriageway runs east along y = 0 with its lanes to the right (south) of it; the
opposite carriageway is a separate edge north of a 1 m median. Ramps join or leave on the
right through an auxiliary (acceleration / deceleration) lane, with explicit connections.
"""

from __future__ import annotations

import math

from simdata.config import ForkLayout, RampLayout, SegmentParams
from simdata.network.ground import Ground, Point2, walk
from simdata.network.plainxml import Connection, PlainNetwork

MEDIAN = 1.0


def _ramp(start: Point2, heading: float, ramp: RampLayout, turn_sign: float, tail: float = 0.0) -> list[Point2]:
    """Ramp polyline from ``start``: an arc of ``angle`` then a straight, ``ramp_length`` in all
    (plus ``tail`` m more straight)."""
    turn = math.radians(ramp.angle) * turn_sign
    return walk(start, heading, [(0.6 * ramp.ramp_length, turn), (0.4 * ramp.ramp_length + tail, 0.0)])


def _opposite(g: Ground, x_end: float):
    """The westbound carriageway as one straight edge north of the median."""
    east, west = g.node("OE", x_end, MEDIAN), g.node("OW", 0.0, MEDIAN)
    return (east, west), g.edge("opposite", east, west, priority=3)


def highway_merge(params: SegmentParams) -> PlainNetwork:
    """Main road A-M-B-C; the on-ramp joins at M as lane 0 of the acceleration lane M-B,
    which merges into the main road's lane 0 at B."""
    ramp: RampLayout = params.layout
    g, n, length, w = Ground(params.road), params.road.lanes, params.road.length, params.road.lane_width
    xm, xb = length, length + ramp.parallel_length
    a, m, b, c = (g.node(k, x, 0.0) for k, x in (("A", 0.0), ("M", xm), ("B", xb), ("C", xb + length)))
    points = list(reversed(_ramp((xm, -n * w), math.pi, ramp, +1.0)))
    r = g.node("R", *points[0])
    (oe, ow), opposite = _opposite(g, c.x)
    edges = (g.edge("AM", a, m, priority=3), g.edge("MB", m, b, lanes=n + 1, priority=3),
             g.edge("BC", b, c, priority=3), opposite,
             g.edge("ramp", r, m, points, lanes=1, speed=0.7 * params.road.speed, priority=1))
    cons = [Connection("ramp", "MB", 0, 0), *(Connection("AM", "MB", j, j + 1) for j in range(n)),
            Connection("MB", "BC", 0, 0), *(Connection("MB", "BC", j, j - 1) for j in range(1, n + 1))]
    return PlainNetwork((a, m, b, c, r, oe, ow), edges, tuple(cons))


def fork(params: SegmentParams) -> PlainNetwork:
    """``off_ramp``: main road A-P-D-C, a deceleration lane P-D whose lane 0 leaves as the ramp
    at D. ``split``: road A-D of at least two lanes splits at D into a left and a right branch
    (each ``ramp_length + road.length / 2`` long)."""
    layout: ForkLayout = params.layout
    return _off_ramp(params, layout.ramp) if layout.kind == "off_ramp" else _split(params, layout.ramp)


def _off_ramp(params: SegmentParams, ramp: RampLayout) -> PlainNetwork:
    g, n, length, w = Ground(params.road), params.road.lanes, params.road.length, params.road.lane_width
    xp, xd = length, length + ramp.parallel_length
    a, p, d, c = (g.node(k, x, 0.0) for k, x in (("A", 0.0), ("P", xp), ("D", xd), ("C", xd + length)))
    points = _ramp((xd, -n * w), 0.0, ramp, -1.0)
    r = g.node("R", *points[-1])
    (oe, ow), opposite = _opposite(g, c.x)
    edges = (g.edge("AP", a, p, priority=3), g.edge("PD", p, d, lanes=n + 1, priority=3),
             g.edge("DC", d, c, priority=3), opposite,
             g.edge("ramp", d, r, points, lanes=1, speed=0.7 * params.road.speed, priority=1))
    cons = [Connection("AP", "PD", 0, 0), *(Connection("AP", "PD", j, j + 1) for j in range(n)),
            Connection("PD", "ramp", 0, 0), *(Connection("PD", "DC", j, j - 1) for j in range(1, n + 1))]
    return PlainNetwork((a, p, d, c, r, oe, ow), edges, tuple(cons))


def _split(params: SegmentParams, ramp: RampLayout) -> PlainNetwork:
    g, length, w = Ground(params.road), params.road.length, params.road.lane_width
    total = max(2, params.road.lanes)
    n_right = total // 2
    n_left = total - n_right
    half = RampLayout(ramp.ramp_length, 0.0, 0.5 * ramp.angle)
    a, d = g.node("A", 0.0, 0.0), g.node("D", length, 0.0)
    # the branches carry on for half a road length so a drive onto either has room
    left_pts = _ramp((length, 0.0), 0.0, half, +1.0, 0.5 * length)
    right_pts = _ramp((length, -n_left * w), 0.0, half, -1.0, 0.5 * length)
    left, right = g.node("L", *left_pts[-1]), g.node("R", *right_pts[-1])
    edges = (g.edge("AD", a, d, lanes=total, priority=3),
             g.edge("left", d, left, left_pts, lanes=n_left, priority=2),
             g.edge("right", d, right, right_pts, lanes=n_right, priority=2))
    cons = [*(Connection("AD", "right", j, j) for j in range(n_right)),
            *(Connection("AD", "left", j, j - n_right) for j in range(n_right, total))]
    return PlainNetwork((a, d, left, right), edges, tuple(cons))

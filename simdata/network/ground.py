"""Placing plain-XML elements on the segment's ground: tilted plane, lane defaults, polylines.

The ground is a plane rising along +x with the sampled road grade, so every node and shape
point gets ``z = grade * x`` and SUMO's lane shapes come out 3-D and kink-free.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from simdata.config import RoadParams
from simdata.network.plainxml import Edge, Node, Point

SIDEWALK_WIDTH = 2.0
ARC_STEP = 2.0  # m between shape points on arcs

Point2 = tuple[float, float]


def walk(start: Point2, heading: float, legs: list[tuple[float, float]]) -> list[Point2]:
    """Trace a polyline from ``start`` (heading in radians from +x).

    Each leg is ``(length, turn)``: ``turn`` is the heading change in radians over the leg
    (0 = straight, > 0 = left / counter-clockwise). Arcs get a point every ``ARC_STEP`` m.
    """
    x, y = start
    points = [(x, y)]
    for length, turn in legs:
        steps = 1 if turn == 0 else max(2, math.ceil(length / ARC_STEP))
        for _ in range(steps):
            mid = heading + 0.5 * turn / steps  # chord direction of a circular sub-arc
            chord = length / steps if turn == 0 else 2 * (length / turn) * math.sin(0.5 * turn / steps)
            x, y = x + chord * math.cos(mid), y + chord * math.sin(mid)
            heading += turn / steps
            points.append((x, y))
    return points


def arc(center: Point2, radius: float, a0: float, a1: float) -> list[Point2]:
    """Points on a circle from angle ``a0`` to ``a1`` (radians, counter-clockwise if a1 > a0)."""
    steps = max(2, math.ceil(abs(a1 - a0) * radius / ARC_STEP))
    return [(center[0] + radius * math.cos(a0 + (a1 - a0) * i / steps),
             center[1] + radius * math.sin(a0 + (a1 - a0) * i / steps)) for i in range(steps + 1)]


def offset(points: list[Point2], dist: float) -> list[Point2]:
    """Shift the first and last point ``dist`` m to the right of the local direction."""
    def shifted(p: Point2, q: Point2, at: Point2) -> Point2:
        dx, dy = q[0] - p[0], q[1] - p[1]
        n = math.hypot(dx, dy)
        return (at[0] + dist * dy / n, at[1] - dist * dx / n)
    return [shifted(points[0], points[1], points[0]), *points[1:-1], shifted(points[-2], points[-1], points[-1])]


@dataclass(frozen=True)
class Ground:
    """Makes nodes and edges with the segment's road properties on the tilted ground.

    Attributes:
        road: the segment's road values.
    """

    road: RoadParams

    def z(self, x: float) -> float:
        return self.road.grade * x

    def lift(self, points: list[Point2]) -> tuple[Point, ...]:
        return tuple((x, y, self.z(x)) for x, y in points)

    def node(self, id: str, x: float, y: float, type: str = "priority") -> Node:
        return Node(id, x, y, self.z(x), type)

    @property
    def sidewalk(self) -> float:
        return SIDEWALK_WIDTH if self.road.crosswalks else 0.0

    def edge(self, id: str, src: Node, dst: Node, points: list[Point2] | None = None, *,
             lanes: int | None = None, speed: float | None = None, priority: int = 1,
             sidewalk: float = 0.0) -> Edge:
        """An edge; ``points`` is its full 2-D polyline (omit for a straight edge node to node)."""
        return Edge(id, src.id, dst.id, lanes or self.road.lanes, speed or self.road.speed,
                    self.road.lane_width, self.lift(points) if points else (), priority, sidewalk)

    def two_way(self, fwd: str, back: str, a: Node, b: Node, points: list[Point2] | None = None,
                **kw) -> tuple[Edge, Edge]:
        """Both directions of a road from ``a`` to ``b`` (``back`` follows the reversed polyline)."""
        rev = list(reversed(points)) if points else None
        return self.edge(fwd, a, b, points, **kw), self.edge(back, b, a, rev, **kw)

"""Junction families: ``t_junction``, ``crossroad`` (with left-turn lanes) and ``roundabout``.

Arms are numbered counter-clockwise by their direction from the centre. Arm ``i`` has edges
``in<i>`` (towards the centre) and ``out<i>`` (away from it); a crossroad turn lane splits
the incoming road into ``in<i>`` (far part) and ``turn<i>`` (last metres, one lane more).
"""

from __future__ import annotations

import math

from simdata.config import CrossroadLayout, RoundaboutLayout, SegmentParams, TJunctionLayout
from simdata.network.ground import Ground, arc
from simdata.network.plainxml import Connection, Crossing, Edge, Node, PlainNetwork, Roundabout


def _polar(angle_deg: float, dist: float) -> tuple[float, float]:
    a = math.radians(angle_deg)
    return dist * math.cos(a), dist * math.sin(a)


def _star(params: SegmentParams, angles: list[float], priorities: list[int]) -> PlainNetwork:
    """Arms at the given angles (degrees) meeting at node ``C``, crossings over every arm if on."""
    g, length = Ground(params.road), params.road.length
    center = g.node("C", 0.0, 0.0, params.road.junction)
    nodes, edges, crossings = [center], [], []
    for i, (angle, prio) in enumerate(zip(angles, priorities)):
        outer = g.node(f"O{i}", *_polar(angle, length))
        nodes.append(outer)
        edges += g.two_way(f"in{i}", f"out{i}", outer, center, priority=prio, sidewalk=g.sidewalk)
        if g.sidewalk:
            crossings.append(Crossing("C", (f"in{i}", f"out{i}")))
    return PlainNetwork(tuple(nodes), tuple(edges), crossings=tuple(crossings))


def t_junction(params: SegmentParams) -> PlainNetwork:
    """A through road (east-west, higher priority) and a stem from the south, skewed by ``skew``."""
    layout: TJunctionLayout = params.layout
    return _star(params, [0.0, 180.0, 270.0 + layout.skew], [2, 2, 1])


def crossroad(params: SegmentParams) -> PlainNetwork:
    """A 4-way junction; with ``turn_lane`` every approach widens by one left-turn lane for the
    last ``turn_lane_length`` m before the junction, with explicit connections (left lane turns left, lane 0 may
    also turn right, the others go straight)."""
    layout: CrossroadLayout = params.layout
    plain = _star(params, [0.0, 90.0, 180.0, 270.0], [2, 1, 2, 1])
    if not layout.turn_lane:
        return plain
    g, n = Ground(params.road), params.road.lanes
    # the turn lane is measured from the junction's edge, roughly the crossing road's half width
    clearance = (n + 1) * params.road.lane_width + g.sidewalk + (5.0 if g.sidewalk else 1.0)
    by_id = {e.id: e for e in plain.edges}
    nodes, edges, cons = list(plain.nodes), [e for e in plain.edges if not e.id.startswith("in")], []
    for i in range(4):
        far: Edge = by_id[f"in{i}"]
        split = g.node(f"T{i}", *_polar(90.0 * i, layout.turn_lane_length + clearance))
        outer = next(nd for nd in nodes if nd.id == far.src)
        center: Node = nodes[0]
        edges += [g.edge(f"in{i}", outer, split, priority=far.priority, sidewalk=far.sidewalk),
                  g.edge(f"turn{i}", split, center, lanes=n + 1, priority=far.priority, sidewalk=far.sidewalk)]
        nodes.append(split)
        right, straight, left = f"out{(i + 1) % 4}", f"out{(i + 2) % 4}", f"out{(i + 3) % 4}"
        cons.append(Connection(f"turn{i}", right, 0, 0))
        cons += [Connection(f"turn{i}", straight, j, j) for j in range(n)]
        cons.append(Connection(f"turn{i}", left, n, n - 1))
    crossings = tuple(Crossing(x.node, tuple(e.replace("in", "turn") for e in x.edges)) for x in plain.crossings)
    return PlainNetwork(tuple(nodes), tuple(edges), tuple(cons), crossings)


def roundabout(params: SegmentParams) -> PlainNetwork:
    """A counter-clockwise ring of ``radius`` with ``arms`` evenly spaced two-way approaches.

    Arms have ``min(road.lanes, ring_lanes)`` lanes each way, so every entry lane reaches the ring.
    """
    layout: RoundaboutLayout = params.layout
    g, length, k = Ground(params.road), params.road.length, layout.arms
    ring_speed = min(params.road.speed, 8.0)
    angles = [2 * math.pi * i / k - math.pi / 2 for i in range(k)]
    ring = [g.node(f"R{i}", layout.radius * math.cos(a), layout.radius * math.sin(a)) for i, a in enumerate(angles)]
    nodes, edges = list(ring), []
    for i, a in enumerate(angles):
        outer = g.node(f"O{i}", (layout.radius + length) * math.cos(a), (layout.radius + length) * math.sin(a))
        nodes.append(outer)
        # an arm is never wider than the ring: netconvert leaves extra entry lanes unconnected
        edges += g.two_way(f"in{i}", f"out{i}", outer, ring[i], lanes=min(params.road.lanes, layout.ring_lanes))
        j = (i + 1) % k
        points = arc((0.0, 0.0), layout.radius, a, a + 2 * math.pi / k)
        edges.append(g.edge(f"ring{i}", ring[i], ring[j], points, lanes=layout.ring_lanes,
                            speed=ring_speed, priority=3))
    marker = Roundabout(tuple(n.id for n in ring), tuple(f"ring{i}" for i in range(k)))
    return PlainNetwork(tuple(nodes), tuple(edges), roundabouts=(marker,))

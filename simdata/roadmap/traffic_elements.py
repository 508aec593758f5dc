"""Traffic-light heads and turn-arrow road signs as world-frame panels, with lcte links.

Heads: per (traffic light, incoming edge), the approach's TLS link indices are grouped by
their *signal signature* -- the colour each shows in every phase of every programme of
the TLS (programmes by id, phases in order; ``G``/``g`` green, ``y``/``Y`` yellow,
``r``/``R``/``s``/``u`` red, anything else unknown). One head per group: the links of a
head show the same colour in every phase, so ``light_attribute`` is exact. The ordinary
approach has one group (one head); a protected left, or any movement with a phase of its
own, gets a head of its own. A head's ``link_indices`` are its group's; its lcte lanes are
the incoming lanes whose connections use those indices plus those connections' via lanes.
Ids: ``tl_<tls>_<edge>`` for the main group (most links; ties: lowest link index), then
``tl_<tls>_<edge>_<k>``, k = 1, 2, ... in order of their lowest link index.

Placement (a front camera at 1.5 m, x forward, must see them while approaching and
while waiting at the stop line):

* Light: the main head hangs on a mast arm over the middle of the approach's lanes at the
  *far side* of the junction (where the approach's straight-ahead ray leaves the junction
  shape, +1 m, clamped to 10..40 m past the stop line), centre 5 m above the road,
  0.4 x 1.1 m, facing the approaching traffic. Every further head of the approach hangs
  beside it, ``LIGHT_PITCH`` apart, on the side of its lanes: to the left when its lanes
  lie (on average) at least as far left as the main head's (a left-arrow head), else to
  the right; further heads on the same side go further out.
* Sign: at the roadside right of the approach, 1 m outside its right border and 10 m
  before the stop line, 0.8 x 0.8 m, centre 2.5 m up; one sign per (approach, attribute),
  in attribute order on a two-column board (0.9 m pitch, second column further right,
  later rows higher), facing the approaching traffic.

Signs exist only at intersections (``junctions.is_intersection``) that are not part of a
roundabout (arrow signs on a ring would be noise). Arrow attributes come
from SUMO connection directions; prohibition signs are defined in ``prohibitions``.
"""

from __future__ import annotations

import math
from collections import Counter

import numpy as np
from shapely.geometry import LineString, Polygon

from simdata.records import Lane, TEAttribute, TECategory, TrafficElement
from simdata.roadmap.junctions import (
    approach_lanes,
    incoming_approaches,
    is_intersection,
    vehicle_connections,
)
from simdata.roadmap.polyline import end_direction, point_before_end, start_direction

LIGHT_WIDTH, LIGHT_HEIGHT, LIGHT_ELEVATION, LIGHT_PITCH = 0.4, 1.1, 5.0, 0.7
LIGHT_MIN_REACH, LIGHT_MAX_REACH, LIGHT_FALLBACK_REACH = 10.0, 40.0, 12.0
SIGN_SIZE, SIGN_ELEVATION, SIGN_PITCH = 0.8, 2.5, 0.9
SIGN_SETBACK, SIGN_KERB_GAP = 10.0, 1.0

DIRECTION_ATTRIBUTE = {
    "s": TEAttribute.GO_STRAIGHT, "l": TEAttribute.TURN_LEFT, "r": TEAttribute.TURN_RIGHT,
    "t": TEAttribute.U_TURN, "T": TEAttribute.U_TURN,
    "L": TEAttribute.SLIGHT_LEFT, "R": TEAttribute.SLIGHT_RIGHT,
}
# prohibition -> (geometric leg kind, SUMO directions that count as making that movement)
PROHIBITIONS = {
    TEAttribute.NO_LEFT_TURN: ("left", frozenset("l")),
    TEAttribute.NO_RIGHT_TURN: ("right", frozenset("r")),
    TEAttribute.NO_U_TURN: ("u_turn", frozenset("tT")),
}
STATE_COLOUR = {
    "G": TEAttribute.GREEN, "g": TEAttribute.GREEN,
    "y": TEAttribute.YELLOW, "Y": TEAttribute.YELLOW,
    "r": TEAttribute.RED, "R": TEAttribute.RED, "s": TEAttribute.RED, "u": TEAttribute.RED,
}
TIE_ORDER = (TEAttribute.YELLOW, TEAttribute.RED, TEAttribute.GREEN, TEAttribute.UNKNOWN)


def light_attribute(te: TrafficElement, state: str) -> TEAttribute:
    """Colour a light head shows for a TLS state string.

    Each of the head's link indices maps its state char to a colour: ``G``/``g`` green,
    ``y``/``Y`` yellow, ``r``/``R``/``s``/``u`` red, anything else (``o``/``O`` off) unknown.
    The head shows the colour its links have. ``build_lights`` gives a head only links with
    the same signal signature, so for the states of the net's programme they always agree;
    should they not (a state from elsewhere), the head shows the colour most of its links
    have, ties going to the more restrictive colour (yellow > red > green > unknown).
    No links, or an index past the string: unknown.
    """
    if not te.link_indices or max(te.link_indices) >= len(state):
        return TEAttribute.UNKNOWN
    votes = Counter(STATE_COLOUR.get(state[i], TEAttribute.UNKNOWN) for i in te.link_indices)
    best = max(votes.values())
    return next(colour for colour in TIE_ORDER if votes.get(colour) == best)


def via_chain(net, conn) -> list[str]:
    """Internal lane ids a connection runs through, in order (``:J_3_0``, ``:J_12_0``, ...)."""
    chain, via = [], conn.getViaLaneID()
    target = conn.getToLane().getID()
    while via and via not in chain:
        chain.append(via)
        onward = [c for c in net.getLane(via).getOutgoing() if c.getToLane().getID() == target]
        via = onward[0].getViaLaneID() if onward else ""
    return chain


def _kept_approach_lanes(edge, lanes: dict[str, Lane]) -> list[Lane]:
    """Kept ``Lane`` records of an approach, rightmost first."""
    return [lanes[sl.getID()] for sl in approach_lanes(edge) if sl.getID() in lanes]


def _light_reach(node, start_xy: np.ndarray, direction: np.ndarray) -> float:
    """Distance from the stop line to the far side of the junction along ``direction``."""
    shape = node.getShape()
    if len(shape) < 3:
        return LIGHT_FALLBACK_REACH
    junction = Polygon(shape).buffer(0)
    ray = LineString([start_xy, start_xy + direction[:2] * 2 * LIGHT_MAX_REACH])
    hit = ray.intersection(junction)
    if hit.is_empty:
        return LIGHT_FALLBACK_REACH
    coords = np.asarray([c for g in getattr(hit, "geoms", [hit]) for c in g.coords])
    reach = float(np.max((coords - start_xy) @ direction[:2])) + 1.0
    return float(np.clip(reach, LIGHT_MIN_REACH, LIGHT_MAX_REACH))


def programme_states(tls) -> list[str]:
    """State strings of every phase of every programme of a TLS (programmes by id, phases in order)."""
    programs = tls.getPrograms()
    return [phase.state for pid in sorted(programs) for phase in programs[pid].getPhases()]


def signal_signature(states: list[str], index: int) -> tuple[TEAttribute, ...]:
    """The colour link ``index`` shows in each state (unknown where a state is too short)."""
    return tuple(STATE_COLOUR.get(state[index], TEAttribute.UNKNOWN) if index < len(state) else TEAttribute.UNKNOWN
                 for state in states)


def _controlled_connections(edge, tls_id: str) -> list:
    """(incoming SUMO lane, connection) for the approach's connections controlled by ``tls_id``."""
    return [(sumo_lane, conn) for sumo_lane in approach_lanes(edge) for conn in vehicle_connections(sumo_lane)
            if conn.getTLSID() == tls_id and conn.getTLLinkIndex() >= 0]


def signal_groups(edge, tls_id: str, states: list[str]) -> list[list[tuple]]:
    """The approach's controlled connections grouped by signal signature, main group first.

    Main group: the most link indices (ties: the lowest index); the others follow in order
    of their lowest link index.
    """
    groups: dict[tuple, list[tuple]] = {}
    for sumo_lane, conn in _controlled_connections(edge, tls_id):
        groups.setdefault(signal_signature(states, conn.getTLLinkIndex()), []).append((sumo_lane, conn))

    def indices(group):
        return {conn.getTLLinkIndex() for _, conn in group}

    ordered = sorted(groups.values(), key=lambda g: min(indices(g)))
    main = min(ordered, key=lambda g: (-len(indices(g)), min(indices(g))))
    return [main] + [g for g in ordered if g is not main]


def _mean_lane_index(group: list[tuple]) -> float:
    return float(np.mean([sumo_lane.getIndex() for sumo_lane, _ in group]))


def light_heads(net, node, edge, tls_id: str, states: list[str], lanes: dict[str, Lane]) -> list[TrafficElement]:
    """The heads for one (traffic light, approach edge): one per signal group with a kept lane."""
    approach = _kept_approach_lanes(edge, lanes)
    if not approach:
        return []
    ends_world = np.stack([lane.centerline[-1] for lane in approach])
    direction = np.sum([end_direction(lane.centerline) for lane in approach], axis=0)
    direction /= np.linalg.norm(direction)
    left = np.array([-direction[1], direction[0], 0.0])
    stop_center = ends_world.mean(axis=0)
    reach = _light_reach(node, stop_center[:2], direction)
    main_center = stop_center + direction * reach + np.array([0.0, 0.0, LIGHT_ELEVATION])
    groups = signal_groups(edge, tls_id, states)
    main_side = _mean_lane_index(groups[0])
    used = {+1: 0, -1: 0}  # heads already beside the main one, per side (+1 left, -1 right)
    heads = []
    for k, group in enumerate(groups):
        lateral = 0.0
        if k:
            side = +1 if _mean_lane_index(group) >= main_side else -1
            used[side] += 1
            lateral = side * used[side] * LIGHT_PITCH
        lane_ids = {sumo_lane.getID() for sumo_lane, _ in group}
        for _, conn in group:
            lane_ids.update(via_chain(net, conn))
        kept = tuple(sorted(i for i in lane_ids if i in lanes))
        if not kept:
            continue
        heads.append(TrafficElement(
            id=f"tl_{tls_id}_{edge.getID()}" + (f"_{k}" if k else ""), category=TECategory.TRAFFIC_LIGHT,
            attribute=TEAttribute.UNKNOWN, center=main_center + left * lateral,
            normal=-direction, width=LIGHT_WIDTH, height=LIGHT_HEIGHT, lane_ids=kept, tls_id=tls_id,
            link_indices=tuple(sorted({conn.getTLLinkIndex() for _, conn in group}))))
    return heads


def build_lights(net, lanes: dict[str, Lane]) -> list[TrafficElement]:
    """All light heads of the network (``net`` read with its TLS programmes)."""
    states = {tls.getID(): programme_states(tls) for tls in net.getTrafficLights()}
    heads = []
    for node in sorted(net.getNodes(), key=lambda n: n.getID()):
        for edge in incoming_approaches(node):
            tls_ids = {c.getTLSID() for sl in approach_lanes(edge) for c in vehicle_connections(sl)
                       if c.getTLSID() and c.getTLLinkIndex() >= 0}
            for tls_id in sorted(tls_ids):
                heads.extend(light_heads(net, node, edge, tls_id, states.get(tls_id, []), lanes))
    return heads


def _turn_angle_deg(heading_in: np.ndarray, heading_out: np.ndarray) -> float:
    """Signed heading change in degrees, positive = to the left."""
    cross = heading_in[0] * heading_out[1] - heading_in[1] * heading_out[0]
    return math.degrees(math.atan2(cross, float(heading_in[:2] @ heading_out[:2])))


def leg_kind(approach, out_edge, heading_in: np.ndarray) -> str:
    """Geometric kind of an outgoing edge seen from an approach: u_turn, left, right or straight."""
    if out_edge.getToNode() is approach.getFromNode():
        return "u_turn"
    out_lanes = approach_lanes(out_edge)
    angle = _turn_angle_deg(heading_in, start_direction(np.asarray(out_lanes[0].getShape3D())))
    if 30.0 < angle < 150.0:
        return "left"
    if -150.0 < angle < -30.0:
        return "right"
    return "straight"


def approach_directions(edge) -> dict[str, set[str]]:
    """SUMO direction -> ids of the approach's lanes with a connection in that direction."""
    out: dict[str, set[str]] = {}
    for sumo_lane in approach_lanes(edge):
        for conn in vehicle_connections(sumo_lane):
            out.setdefault(conn.getDirection(), set()).add(sumo_lane.getID())
    return out


def prohibitions(node, edge, lanes: dict[str, Lane]) -> list[TEAttribute]:
    """Prohibition signs of one approach.

    NO_<X> applies when the junction has an outgoing leg of kind X as seen from this
    approach (u_turn: the reverse edge; left/right: heading change of 30..150 degrees),
    the approach has no connection into that leg, and some *other* approach of the same
    junction does make an X movement -- so a prohibition is only signed where the movement
    exists at the junction but is withheld from this approach.
    """
    approach = _kept_approach_lanes(edge, lanes)
    heading_in = end_direction(approach[-1].centerline)
    reached = {c.getTo().getID() for sl in approach_lanes(edge) for c in vehicle_connections(sl)}
    others = [e for e in incoming_approaches(node) if e is not edge]
    other_dirs = {d for e in others for d in approach_directions(e)}
    result = []
    for attribute, (kind, dirs) in PROHIBITIONS.items():
        legs = [out for out in node.getOutgoing()
                if out.getFunction() == "" and approach_lanes(out) and leg_kind(edge, out, heading_in) == kind]
        if legs and not any(leg.getID() in reached for leg in legs) and other_dirs & dirs:
            result.append(attribute)
    return result


def _sign_panel(edge_id: str, attribute: TEAttribute, slot: int, rightmost: Lane,
                lane_ids) -> TrafficElement:
    """One sign panel at board position ``slot`` (column ``slot % 2``, row ``slot // 2``)."""
    base, tangent = point_before_end(rightmost.centerline, SIGN_SETBACK)
    right = np.array([tangent[1], -tangent[0], 0.0])
    lateral = 0.5 * rightmost.width + SIGN_KERB_GAP + SIGN_PITCH * (slot % 2)
    center = base + right * lateral + np.array([0.0, 0.0, SIGN_ELEVATION + SIGN_PITCH * (slot // 2)])
    return TrafficElement(
        id=f"sign_{edge_id}_{attribute.name.lower()}", category=TECategory.ROAD_SIGN, attribute=attribute,
        center=center, normal=-tangent, width=SIGN_SIZE, height=SIGN_SIZE,
        lane_ids=tuple(sorted(lane_ids)))


def approach_signs(node, edge, lanes: dict[str, Lane]) -> list[TrafficElement]:
    """Arrow and prohibition signs for one approach, linked to the lanes they apply to."""
    approach = _kept_approach_lanes(edge, lanes)
    if not approach:
        return []
    links: dict[TEAttribute, set[str]] = {}
    for direction, lane_ids in approach_directions(edge).items():
        if direction in DIRECTION_ATTRIBUTE:
            links.setdefault(DIRECTION_ATTRIBUTE[direction], set()).update(lane_ids)
    for attribute in prohibitions(node, edge, lanes):
        links[attribute] = {lane.id for lane in approach}
    signs = []
    for slot, attribute in enumerate(sorted(links)):
        kept = {i for i in links[attribute] if i in lanes}
        if kept:
            signs.append(_sign_panel(edge.getID(), attribute, slot, approach[0], kept))
    return signs


def build_signs(net, lanes: dict[str, Lane]) -> list[TrafficElement]:
    """All road signs of the network (intersections outside roundabouts only)."""
    ring_nodes = {node_id for ring in net.getRoundabouts() for node_id in ring.getNodes()}
    signs = []
    for node in sorted(net.getNodes(), key=lambda n: n.getID()):
        if is_intersection(node) and node.getID() not in ring_nodes:
            for edge in incoming_approaches(node):
                signs.extend(approach_signs(node, edge, lanes))
    return signs

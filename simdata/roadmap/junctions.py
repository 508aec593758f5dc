"""Junction-level views of a SUMO network: approaches, legs and their vehicle connections."""

from __future__ import annotations

from simdata.roadmap.lanes import is_vehicle_lane

MINOR_STATES = frozenset("msw")  # SUMO link states that must yield: minor, stop sign, all-way stop


def vehicle_connections(sumo_lane) -> list:
    """The lane's outgoing connections into vehicle lanes, in SUMO order."""
    return [c for c in sumo_lane.getOutgoing() if is_vehicle_lane(c.getToLane())]


def approach_lanes(edge) -> list:
    """Vehicle lanes of a normal edge, rightmost first."""
    return [lane for lane in edge.getLanes() if is_vehicle_lane(lane)]


def normal_vehicle_edges(edges) -> list:
    """Non-internal edges that have at least one vehicle lane, sorted by id."""
    return sorted((e for e in edges if e.getFunction() == "" and approach_lanes(e)), key=lambda e: e.getID())


def incoming_approaches(node) -> list:
    """Normal vehicle edges entering ``node`` that have at least one vehicle connection, sorted by id."""
    return [e for e in normal_vehicle_edges(node.getIncoming())
            if any(vehicle_connections(lane) for lane in approach_lanes(e))]


def leg_count(node) -> int:
    """Number of distinct neighbouring nodes reached by normal vehicle edges (in or out)."""
    neighbours = {e.getFromNode().getID() for e in normal_vehicle_edges(node.getIncoming())}
    neighbours |= {e.getToNode().getID() for e in normal_vehicle_edges(node.getOutgoing())}
    return len(neighbours)


def is_intersection(node) -> bool:
    """A real intersection: >= 3 legs, and >= 2 edges both in and out (excludes merges, forks, bends)."""
    return (leg_count(node) >= 3 and len(normal_vehicle_edges(node.getIncoming())) >= 2
            and len(normal_vehicle_edges(node.getOutgoing())) >= 2)


def connector_nodes(net) -> set[str]:
    """Ids of the junctions whose internal lanes are connectors: intersections and roundabout nodes."""
    ring_nodes = {node_id for ring in net.getRoundabouts() for node_id in ring.getNodes()}
    return {node.getID() for node in net.getNodes() if is_intersection(node) or node.getID() in ring_nodes}


def is_signalised(sumo_lane) -> bool:
    """True if any vehicle connection of the lane is controlled by a traffic light."""
    return any(c.getTLSID() and c.getTLLinkIndex() >= 0 for c in vehicle_connections(sumo_lane))


def approach_yields(edge) -> bool:
    """True if the edge is a minor approach: some connection yields (m / s / w), none has priority (M).

    Judged per edge, so the major road's left-turn lane (minor only for its turn) is not a
    yielding approach.
    """
    states = {c.getState() for lane in approach_lanes(edge) for c in vehicle_connections(lane)}
    return bool(states & MINOR_STATES) and "M" not in states

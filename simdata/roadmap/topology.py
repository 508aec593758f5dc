"""Lane-to-lane successor graph from SUMO connections.

A connection ``from_lane -> to_lane`` with a via lane becomes ``from_lane -> via``; the
via lane has its own connection onward (to the next via lane of a split internal
connection, ``:J_3_0 -> :J_12_0``, or to ``to_lane``), so chains of any length come out
of the same rule. A connection without a via lane links ``from_lane -> to_lane`` directly.
Degenerate lanes are removed and their predecessors linked to their successors.
"""

from __future__ import annotations

from simdata.roadmap.lanes import is_vehicle_lane


def successor_ids(sumo_lane, vehicle_lane_ids: set[str]) -> set[str]:
    """Ids of the lanes the end of ``sumo_lane`` continues into (vehicle lanes only)."""
    out = set()
    for conn in sumo_lane.getOutgoing():
        to_lane = conn.getToLane()
        if not is_vehicle_lane(to_lane):
            continue
        via = conn.getViaLaneID()
        out.add(via if via and via in vehicle_lane_ids else to_lane.getID())
    return {lane_id for lane_id in out if lane_id in vehicle_lane_ids}


def successor_graph(sumo_lanes: dict[str, object]) -> dict[str, set[str]]:
    """lane id -> successor lane ids, for every vehicle lane."""
    ids = set(sumo_lanes)
    return {lane_id: successor_ids(lane, ids) for lane_id, lane in sumo_lanes.items()}


def bypass_lanes(graph: dict[str, set[str]], dropped: set[str]) -> dict[str, set[str]]:
    """Remove ``dropped`` lanes, linking each predecessor to each (transitive) successor."""
    def kept_successors(lane_id: str, seen: set[str]) -> set[str]:
        result = set()
        for nxt in graph.get(lane_id, ()):
            if nxt not in dropped:
                result.add(nxt)
            elif nxt not in seen:
                seen.add(nxt)
                result |= kept_successors(nxt, seen)
        return result

    return {lane_id: kept_successors(lane_id, set()) for lane_id in graph if lane_id not in dropped}


def lane_edge_pairs(graph: dict[str, set[str]], lane_index: dict[str, int]) -> tuple[tuple[int, int], ...]:
    """Sorted (i, j) index pairs of the successor graph, self-loops removed."""
    pairs = {(lane_index[a], lane_index[b]) for a, succ in graph.items() for b in succ if a != b}
    return tuple(sorted(pairs))

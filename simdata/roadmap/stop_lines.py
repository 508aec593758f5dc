"""Stop lines at lane ends entering a junction.

Rule: a normal vehicle lane gets a stop line at its end if

* any of its connections is controlled by a traffic light (any junction type), or
* it has a connection, its junction is an intersection (>= 3 legs, >= 2 edges in and out;
  see ``junctions.is_intersection``) and its edge is a yielding approach: some connection
  has SUMO state ``m`` (minor, priority junctions), ``s`` (stop sign, priority_stop) or
  ``w`` (allway_stop), and none has ``M`` (so the major road's left-turn lane gets none).

Right-before-left (``=``) junctions get none (they carry no stop markings), nor do
merges, forks and bends: a minor link there is not a stop.
"""

from __future__ import annotations

from simdata.records import Lane, StopLine
from simdata.roadmap.junctions import approach_yields, is_intersection, is_signalised, vehicle_connections


def needs_stop_line(sumo_lane) -> bool:
    """Whether the end of this normal lane carries a stop line (module rule)."""
    if sumo_lane.getEdge().getFunction() != "":
        return False
    if is_signalised(sumo_lane):
        return True
    edge = sumo_lane.getEdge()
    return bool(vehicle_connections(sumo_lane)) and is_intersection(edge.getToNode()) and approach_yields(edge)


def build_stop_lines(sumo_lanes: dict[str, object], lanes: dict[str, Lane]) -> list[StopLine]:
    """Stop lines for the kept lanes, left border end to right border end, sorted by id."""
    stop_lines = []
    for lane_id in sorted(lanes):
        if needs_stop_line(sumo_lanes[lane_id]):
            lane = lanes[lane_id]
            stop_lines.append(StopLine(id=f"stop_{lane_id}", lane_id=lane_id,
                                       points=[lane.left_laneline[-1], lane.right_laneline[-1]]))
    return stop_lines

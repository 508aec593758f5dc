"""Vehicle lanes of a SUMO network as world-frame ``Lane`` records (centerline + lanelines).

Connectors (``is_intersection_or_connector``): a SUMO internal lane is a connector when
its junction is a real intersection (``junctions.is_intersection``: >= 3 legs, >= 2 edges
in and out) or a node of a roundabout (the ring's internal lanes are where entering,
circulating and leaving traffic meet, so they are connectors like an intersection's), or
when it is a turnaround (SUMO direction ``t`` / ``T``). The internal lanes of every other
node -- lane drops and lane additions, merges, forks, splits, bends -- are ordinary road:
``is_intersection_or_connector = False`` and painted like the edges around them.

Laneline rules (OpenLane-V2 types):

* connectors: NONE on both sides (no paint inside junctions);
* every other lane, normal or internal: DASH towards an adjacent vehicle lane of the same
  edge (same direction), SOLID otherwise -- the road edge on the right, and on the left
  either the opposite direction (two-way road) or the road edge (one-way road). Both
  cases are SOLID, so the rule needs no look-up of the opposite edge. SUMO gives the
  parallel internal lanes of one (incoming edge, outgoing edge) pair one internal edge, so
  the rule carries a road's paint through a lane drop or a bend unchanged;
* borders of connected lanes meet exactly at the connection (``joint_normals``).
"""

from __future__ import annotations

import numpy as np

from simdata.geometry import dedupe_polyline, polyline_length
from simdata.records import Lane, LanelineType
from simdata.roadmap.polyline import end_normal, mitre_normals, offset_polyline, start_normal

PEDESTRIAN_FUNCTIONS = frozenset({"crossing", "walkingarea"})
MIN_LANE_LENGTH = 0.1  # metres; shorter lanes are dropped and bypassed in the topology
TURNAROUND_DIRECTIONS = frozenset("tT")


def is_vehicle_lane(sumo_lane) -> bool:
    """True for lanes a passenger car may use (not sidewalks, crossings, walking areas)."""
    return sumo_lane.getEdge().getFunction() not in PEDESTRIAN_FUNCTIONS and sumo_lane.allows("passenger")


def vehicle_lanes(net) -> dict[str, object]:
    """All vehicle lanes of the network (normal and internal), keyed by SUMO lane id."""
    lanes = {}
    for edge in net.getEdges(withInternal=True):
        for sumo_lane in edge.getLanes():
            if is_vehicle_lane(sumo_lane):
                lanes[sumo_lane.getID()] = sumo_lane
    return lanes


def centerline_world(sumo_lane) -> np.ndarray:
    """(N, 3) centerline in driving direction, without repeated points (x/y steps > 1 micron)."""
    return dedupe_polyline(np.asarray(sumo_lane.getShape3D(), dtype=np.float64).reshape(-1, 3),
                           tol=1e-6, xy_only=True)


def is_degenerate(sumo_lane) -> bool:
    """True when a lane is too short to be a lane (SUMO emits near-zero internal lanes)."""
    points_world = centerline_world(sumo_lane)
    return len(points_world) < 2 or polyline_length(points_world) < MIN_LANE_LENGTH


def _neighbour_is_vehicle_lane(sumo_lane, step: int) -> bool:
    """Whether the lane at index ``index + step`` of the same edge exists and carries vehicles."""
    lanes = sumo_lane.getEdge().getLanes()
    k = sumo_lane.getIndex() + step
    return 0 <= k < len(lanes) and is_vehicle_lane(lanes[k])


def is_turnaround(sumo_lane) -> bool:
    """True for the via lane of a turnaround connection (SUMO direction ``t`` / ``T``)."""
    lane_id = sumo_lane.getID()
    return any(conn.getViaLaneID() == lane_id and conn.getDirection() in TURNAROUND_DIRECTIONS
               for from_lane in sumo_lane.getIncoming() for conn in from_lane.getOutgoing())


def is_connector(sumo_lane, connector_nodes: set[str]) -> bool:
    """Whether a lane is an intersection connector (module rule).

    ``connector_nodes`` are the ids of the junctions whose internal lanes all are
    connectors (``junctions.connector_nodes``).
    """
    edge = sumo_lane.getEdge()
    if edge.getFunction() != "internal":
        return False
    return edge.getFromNode().getID() in connector_nodes or is_turnaround(sumo_lane)


def laneline_types(sumo_lane, connector: bool) -> tuple[LanelineType, LanelineType]:
    """(left, right) laneline types following the module rules."""
    if connector:
        return LanelineType.NONE, LanelineType.NONE
    left = LanelineType.DASH if _neighbour_is_vehicle_lane(sumo_lane, +1) else LanelineType.SOLID
    right = LanelineType.DASH if _neighbour_is_vehicle_lane(sumo_lane, -1) else LanelineType.SOLID
    return left, right


def joint_normals(centerlines: dict[str, np.ndarray], graph: dict[str, set[str]]
                  ) -> tuple[dict[str, np.ndarray], dict[str, np.ndarray]]:
    """Border offset directions at lane starts and ends, so borders meet across connections.

    For a connection a -> b: if it is a's only successor and b's only predecessor, both
    ends use the mitre of a's last and b's first segment. Otherwise the lane with the single
    neighbour adopts the neighbour's own normal (a lane feeding several, or fed by several,
    keeps its own). Returns (start normals, end normals) for the lanes that get one.
    """
    preds: dict[str, set[str]] = {lane_id: set() for lane_id in graph}
    for a, succ in graph.items():
        for b in succ:
            preds[b].add(a)
    starts, ends = {}, {}
    for a in sorted(graph):
        for b in sorted(graph[a]):
            n_a, n_b = end_normal(centerlines[a]), start_normal(centerlines[b])
            single_succ, single_pred = len(graph[a]) == 1, len(preds[b]) == 1
            if single_succ and single_pred:
                ends[a] = starts[b] = mitre_normals(n_a, n_b)[0]
            elif single_pred:
                starts[b] = n_a
            elif single_succ:
                ends[a] = n_b
    return starts, ends


def build_lane(sumo_lane, connector: bool, first_normal: np.ndarray | None = None,
               last_normal: np.ndarray | None = None) -> Lane:
    """One ``Lane`` record: centerline, borders offset by +-width/2 (left = +), types, metadata.

    ``connector`` is ``is_connector(sumo_lane, ...)``. ``first_normal`` / ``last_normal``
    override the border offset direction at the ends (see ``joint_normals``).
    """
    points_world = centerline_world(sumo_lane)
    half_width = 0.5 * sumo_lane.getWidth()
    left_type, right_type = laneline_types(sumo_lane, connector)
    edge = sumo_lane.getEdge()
    return Lane(
        id=sumo_lane.getID(),
        centerline=points_world,
        left_laneline=offset_polyline(points_world, +half_width, first_normal, last_normal),
        right_laneline=offset_polyline(points_world, -half_width, first_normal, last_normal),
        left_type=left_type,
        right_type=right_type,
        is_intersection_or_connector=connector,
        width=float(sumo_lane.getWidth()),
        speed=float(sumo_lane.getSpeed()),
        edge_id=edge.getID(),
    )

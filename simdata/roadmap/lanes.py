"""Vehicle lanes of a SUMO network as world-frame ``Lane`` records (centerline + lanelines).

Laneline rules (OpenLane-V2 types):

* junction-internal lanes: NONE on both sides (no paint inside junctions);
* borders of connected lanes meet exactly at the connection (``joint_normals``);
* normal lanes: DASH towards an adjacent vehicle lane of the same edge (same direction),
  SOLID otherwise -- the road edge on the right, and on the left either the opposite
  direction (two-way road) or the road edge (one-way road). Both cases are SOLID, so the
  rule needs no look-up of the opposite edge.
"""

from __future__ import annotations

import numpy as np

from simdata.records import Lane, LanelineType
from simdata.roadmap.polyline import (
    clean_polyline,
    end_normal,
    mitre_normals,
    offset_polyline,
    polyline_length,
    start_normal,
)

PEDESTRIAN_FUNCTIONS = frozenset({"crossing", "walkingarea"})
MIN_LANE_LENGTH = 0.1  # metres; shorter lanes are dropped and bypassed in the topology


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
    """(N, 3) centerline in driving direction, without junction centre points."""
    return clean_polyline(sumo_lane.getShape3D())


def is_degenerate(sumo_lane) -> bool:
    """True when a lane is too short to be a lane (SUMO emits near-zero internal lanes)."""
    points_world = centerline_world(sumo_lane)
    return len(points_world) < 2 or polyline_length(points_world) < MIN_LANE_LENGTH


def _neighbour_is_vehicle_lane(sumo_lane, step: int) -> bool:
    """Whether the lane at index ``index + step`` of the same edge exists and carries vehicles."""
    lanes = sumo_lane.getEdge().getLanes()
    k = sumo_lane.getIndex() + step
    return 0 <= k < len(lanes) and is_vehicle_lane(lanes[k])


def laneline_types(sumo_lane) -> tuple[LanelineType, LanelineType]:
    """(left, right) laneline types following the module rules."""
    if sumo_lane.getEdge().getFunction() == "internal":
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


def build_lane(sumo_lane, first_normal: np.ndarray | None = None, last_normal: np.ndarray | None = None) -> Lane:
    """One ``Lane`` record: centerline, borders offset by +-width/2 (left = +), types, metadata.

    ``first_normal`` / ``last_normal`` override the border offset direction at the ends
    (see ``joint_normals``).
    """
    points_world = centerline_world(sumo_lane)
    half_width = 0.5 * sumo_lane.getWidth()
    left_type, right_type = laneline_types(sumo_lane)
    edge = sumo_lane.getEdge()
    return Lane(
        id=sumo_lane.getID(),
        centerline=points_world,
        left_laneline=offset_polyline(points_world, +half_width, first_normal, last_normal),
        right_laneline=offset_polyline(points_world, -half_width, first_normal, last_normal),
        left_type=left_type,
        right_type=right_type,
        is_intersection_or_connector=edge.getFunction() == "internal",
        width=float(sumo_lane.getWidth()),
        speed=float(sumo_lane.getSpeed()),
        edge_id=edge.getID(),
    )

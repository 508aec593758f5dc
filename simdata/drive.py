"""The ego drive through a SUMO network, sampled at a fixed rate with libsumo.

Conventions:
    * **Ego origin**: the centre of the ego's bounding box projected onto the road surface
      (SUMO reports the centre of the *front bumper*; we move back half the vehicle length
      along the heading). Ego axes: x forward, y left, z up.
    * **Heading**: SUMO angles are navigation headings (degrees, 0 = north, clockwise);
      ``yaw = radians(90 - angle)``, counter-clockwise from world +x (east).
    * **Pitch** from ``vehicle.getSlope`` (degrees, positive uphill); no roll.
    * **Actors**: other vehicles' boxes ``[x, y, z, length, width, height, yaw]`` in the world
      frame, with ``z`` the box centre (road surface + height / 2).
    * **Timestamps**: ``base_timestamp_us + k * round(1e6 / hz)`` for frame ``k``.

Routes: the ego takes, among the longest shortest paths of the network (between fringe
edges when the network has any), one chosen by the seed. It starts ``ego_start`` metres before
the route's first *feature* (:func:`is_feature`: a junction, a roundabout entry, a merge or a
fork; without one, the end of the first edge: a straight road's lane drop, a curve's middle), but
never less than ``ROAD_BEHIND_M`` into the route, so the rear half of the BEV crop and the rear
cameras see road from the first frame. The route is cut to start at the edge the ego starts on.
When the ego reaches the last edge of its route the route is extended by a seeded choice among
the successor edges (no U-turns), so it keeps driving in networks without dead ends. The drive stops early, returning fewer
than ``n_frames`` frames, only when the ego reaches a dead end, is teleported by SUMO, or
the simulation ends. Background traffic: ``n_vehicles`` seeded random trips (shortest paths
between random edges), departing over the warm-up and the first half of the drive.
"""

from __future__ import annotations

import math
from pathlib import Path
from xml.sax.saxutils import quoteattr

import numpy as np
import sumolib

from simdata.bev_raster import X_RANGE
from simdata.config import SIM_STEP_S
from simdata.geometry import rotation_from_yaw_pitch, se3
from simdata.records import EgoFrame

EGO_ID = "ego"
STEP_LENGTH = SIM_STEP_S
#: Default timestamp origin, microseconds (2024-01-01T00:00:00Z).
DEFAULT_BASE_TIMESTAMP_US = 1_704_067_200_000_000
_MAX_PATH_PAIRS = 400
#: metres before the route's first feature where the ego starts (the preset's ``traffic.ego_start``)
DEFAULT_EGO_START_M = 25.0
#: metres of route behind the ego's box centre at its start: the rear half of the 51.2 m BEV crop
ROAD_BEHIND_M = -X_RANGE[0]
#: metres: half an ego length (SUMO places a vehicle by its front bumper) plus a margin
_EGO_HALF_LENGTH_M = 3.0
_ENTRY_TIMEOUT_S = 300.0


class DriveError(RuntimeError):
    """SUMO failed, or no ego route exists in the network."""


def _drivable_edges(net) -> list:
    return [e for e in net.getEdges(withInternal=False)
            if e.getFunction() == "" and e.allows("passenger")]


def _successors(edge) -> list:
    """Drivable outgoing edges of ``edge``, excluding the U-turn back to where it came from."""
    out = [e for e in edge.getOutgoing() if e.getFunction() == "" and e.allows("passenger")
           and e.getToNode() is not edge.getFromNode()]
    return sorted(out, key=lambda e: e.getID())


def is_feature(node) -> bool:
    """A node where the road does more than continue: >= 3 distinct neighbour nodes over drivable
    edges (an intersection, a roundabout entry, a ramp's merge or fork point, a road split)."""
    edges = [e for e in (*node.getIncoming(), *node.getOutgoing())
             if e.getFunction() == "" and e.allows("passenger")]
    neighbours = {(e.getFromNode() if e.getToNode() is node else e.getToNode()).getID() for e in edges}
    return len(neighbours) >= 3


def ego_start_on_route(net, route: list[str], ego_start: float) -> tuple[list[str], float, float]:
    """Where on ``route`` the ego starts: ``ego_start`` m before its first feature, at least
    ``ROAD_BEHIND_M`` into the route (see the module docstring).

    Args:
        net: a ``sumolib`` network.
        route: edge ids of the ego's route.
        ego_start: metres before the feature (the end of the edge that enters it).

    Returns:
        (the route from the edge the ego starts on, SUMO ``departPos`` on that edge in metres,
        the distance from the start to the feature in metres; negative when the road behind
        forced a start past it)
    """
    lengths = [net.getEdge(e).getLength() for e in route]
    ends = np.cumsum(lengths)
    feature = next((k for k, e in enumerate(route[:-1]) if is_feature(net.getEdge(e).getToNode())), 0)
    target = float(ends[feature]) - float(ego_start)
    front = max(target, ROAD_BEHIND_M) + _EGO_HALF_LENGTH_M  # departPos is the front bumper
    front = min(front, float(ends[-1]) - 1.0)
    k = int(np.searchsorted(ends, front, side="right"))
    k = min(k, len(route) - 1)
    start_of_edge = float(ends[k] - lengths[k])
    pos = min(max(front - start_of_edge, 0.0), lengths[k] - 0.5)
    return list(route[k:]), pos, float(ends[feature]) - (start_of_edge + pos - _EGO_HALF_LENGTH_M)


def _shortest(net, a, b) -> tuple[list, float]:
    path, _ = net.getShortestPath(a, b, vClass="passenger")
    if not path:
        return [], 0.0
    return path, sum(e.getLength() for e in path)


def choose_ego_route(net, rng: np.random.Generator, n_candidates: int = 5) -> list[str]:
    """A long route for the ego: a seeded pick among the longest shortest paths.

    Args:
        net: a ``sumolib`` network.
        rng: the seeded generator.
        n_candidates: how many of the longest paths to choose from.

    Returns:
        the edge ids of the route (empty when none exists).
    """
    edges = _drivable_edges(net)
    sources = [e for e in edges if not e.getIncoming()] or edges
    sinks = [e for e in edges if not _successors(e)] or edges
    pairs = [(a, b) for a in sources for b in sinks if a is not b]
    if len(pairs) > _MAX_PATH_PAIRS:
        pick = rng.choice(len(pairs), size=_MAX_PATH_PAIRS, replace=False)
        pairs = [pairs[i] for i in sorted(pick)]
    found = []
    for a, b in pairs:
        path, length = _shortest(net, a, b)
        if len(path) >= 2:
            found.append((length, tuple(e.getID() for e in path)))
    if not found:
        return []
    found.sort(key=lambda item: (-item[0], item[1]))
    best = found[:n_candidates]
    return list(best[int(rng.integers(len(best)))][1])


def _background_trips(net, rng, n_vehicles: int, horizon_s: float) -> list[tuple[float, list[str]]]:
    edges = _drivable_edges(net)
    trips = []
    attempts = 0
    while len(trips) < n_vehicles and attempts < 20 * max(n_vehicles, 1) and len(edges) >= 2:
        attempts += 1
        a, b = rng.choice(len(edges), size=2, replace=False)
        path, _ = _shortest(net, edges[a], edges[b])
        if path:
            trips.append((round(float(rng.uniform(0.0, horizon_s)), 1), [e.getID() for e in path]))
    return trips


def write_routes(path: Path, ego_route: list[str], ego_depart: float, ego_speed_factor: float,
                 trips: list[tuple[float, list[str]]], ego_depart_pos: float = 0.0) -> Path:
    """Write the SUMO route file: the ego and the background vehicles, sorted by departure.

    ``ego_depart_pos`` is where on its first edge the ego is inserted, metres from the edge start.
    """
    vehicles = [(ego_depart, 0, EGO_ID, "ego_type", ego_route)]
    vehicles += [(t, 1, f"bg{k}", "bg_type", r) for k, (t, r) in enumerate(trips)]
    depart_pos = {EGO_ID: f' departPos="{ego_depart_pos:.2f}"'}
    vehicles.sort(key=lambda v: (v[0], v[1], v[2]))
    lines = ['<routes>',
             (f'  <vType id="ego_type" vClass="passenger" speedFactor="{ego_speed_factor:.6g}" '
              'speedDev="0" color="1,0,0"/>'),
             '  <vType id="bg_type" vClass="passenger" speedDev="0.1"/>']
    for depart, _, vid, vtype, route in vehicles:
        lines.append(f'  <vehicle id="{vid}" type="{vtype}" depart="{depart:.1f}" departLane="best" '
                     f'departSpeed="max"{depart_pos.get(vid, "")}>')
        lines.append(f'    <route edges={quoteattr(" ".join(route))}/>')
        lines.append('  </vehicle>')
    lines.append('</routes>')
    path.write_text("\n".join(lines) + "\n")
    return path


def _box_centre(libsumo, vid: str) -> tuple[np.ndarray, float, float, float]:
    """(ground centre (3,), yaw, pitch, length) of a vehicle from its front-bumper position."""
    front = np.array(libsumo.vehicle.getPosition3D(vid), dtype=np.float64)
    yaw = math.radians(90.0 - libsumo.vehicle.getAngle(vid))
    pitch = math.radians(libsumo.vehicle.getSlope(vid))
    length = libsumo.vehicle.getLength(vid)
    forward = np.array([math.cos(yaw) * math.cos(pitch), math.sin(yaw) * math.cos(pitch), math.sin(pitch)])
    return front - 0.5 * length * forward, yaw, pitch, length


def _actors(libsumo) -> np.ndarray:
    rows = []
    for vid in sorted(libsumo.vehicle.getIDList()):
        if vid == EGO_ID:
            continue
        centre, yaw, _, length = _box_centre(libsumo, vid)
        height = libsumo.vehicle.getHeight(vid)
        rows.append([centre[0], centre[1], centre[2] + 0.5 * height, length,
                     libsumo.vehicle.getWidth(vid), height, math.atan2(math.sin(yaw), math.cos(yaw))])
    return np.array(rows, dtype=np.float64).reshape(-1, 7)


def _extend_route(libsumo, net, rng) -> bool:
    """Append a seeded successor edge when the ego is on its last edge; False at a dead end."""
    route = libsumo.vehicle.getRoute(EGO_ID)
    index = libsumo.vehicle.getRouteIndex(EGO_ID)
    if index < len(route) - 1:
        return True
    succ = _successors(net.getEdge(route[-1]))
    if not succ:
        return False
    nxt = succ[int(rng.integers(len(succ)))]
    libsumo.vehicle.setRoute(EGO_ID, list(route[index:]) + [nxt.getID()])
    return True


def drive(net_path: Path, *, seed: int, n_frames: int, hz: float = 2.0, n_vehicles: int = 20,
          ego_speed_factor: float = 1.0, warmup_s: float = 10.0, workdir: Path,
          base_timestamp_us: int | None = None, ego_start: float = DEFAULT_EGO_START_M) -> list[EgoFrame]:
    """Simulate the network and sample the ego's state.

    Args:
        net_path: SUMO ``.net.xml``.
        seed: seeds the route choice and SUMO (``--seed``).
        n_frames: frames wanted.
        hz: sampling rate; ``1 / (hz * 0.1 s)`` must be an integer number of steps.
        n_vehicles: background vehicles.
        ego_speed_factor: the ego's ``speedFactor`` (multiplies the speed limit).
        warmup_s: simulated seconds before the ego departs.
        workdir: where the route file is written.
        base_timestamp_us: timestamp of frame 0, microseconds; default
            ``DEFAULT_BASE_TIMESTAMP_US``.
        ego_start: metres before the route's first feature where the ego starts
            (:func:`ego_start_on_route`).

    Returns:
        up to ``n_frames`` frames, 1 / hz apart (fewer only when the drive ends early; see
        the module docstring).

    Raises:
        DriveError: naming ``net_path`` when SUMO fails or no ego route exists.
    """
    import libsumo  # one simulation per process: imported here, started and closed below

    net_path = Path(net_path)
    steps_per_frame = round(1.0 / (hz * STEP_LENGTH))
    if steps_per_frame < 1 or not math.isclose(steps_per_frame * STEP_LENGTH * hz, 1.0, rel_tol=1e-9):
        raise ValueError(f"drive: hz={hz} is not a whole number of {STEP_LENGTH} s steps")
    frame_us = round(1e6 / hz)
    base = DEFAULT_BASE_TIMESTAMP_US if base_timestamp_us is None else int(base_timestamp_us)
    workdir = Path(workdir)
    workdir.mkdir(parents=True, exist_ok=True)

    try:
        net = sumolib.net.readNet(str(net_path), withInternal=True)
    except Exception as exc:  # sumolib raises assorted parser errors
        raise DriveError(f"cannot read SUMO network {net_path}: {exc}") from exc
    rng = np.random.default_rng(seed)
    ego_route = choose_ego_route(net, rng)
    if not ego_route:
        raise DriveError(f"no drivable ego route in {net_path}")
    trips = _background_trips(net, rng, n_vehicles, warmup_s + 0.5 * n_frames / hz)
    ego_route, depart_pos, _ = ego_start_on_route(net, ego_route, ego_start)
    routes = write_routes(workdir / "routes.rou.xml", ego_route, warmup_s, ego_speed_factor, trips,
                          ego_depart_pos=depart_pos)

    args = ["sumo", "-n", str(net_path), "-r", str(routes), "--seed", str(int(seed)),
            "--step-length", str(STEP_LENGTH), "--no-step-log", "--no-warnings",
            "--ignore-route-errors", "--begin", "0"]
    frames: list[EgoFrame] = []
    started = False
    try:
        try:
            libsumo.start(args)
            started = True
        except Exception as exc:  # FatalTraCIError / TraCIException
            raise DriveError(f"SUMO failed to start on {net_path}: {exc}") from exc
        tls_ids = sorted(libsumo.trafficlight.getIDList())
        step = 0
        entered_at = None
        while len(frames) < n_frames:
            libsumo.simulationStep()
            step += 1
            if EGO_ID in libsumo.simulation.getStartingTeleportIDList():
                break
            present = EGO_ID in libsumo.vehicle.getIDList()
            if entered_at is None:
                if not present:
                    if step * STEP_LENGTH > warmup_s + _ENTRY_TIMEOUT_S or \
                            libsumo.simulation.getMinExpectedNumber() == 0:
                        raise DriveError(f"the ego never entered the simulation of {net_path}")
                    continue
                entered_at = step
            if not present:
                break
            _extend_route(libsumo, net, rng)  # at a dead end the ego drives off and the loop ends
            if (step - entered_at) % steps_per_frame:
                continue
            centre, yaw, pitch, _ = _box_centre(libsumo, EGO_ID)
            frames.append(EgoFrame(
                timestamp=base + len(frames) * frame_us,
                world_SE3_ego=se3(rotation_from_yaw_pitch(yaw, pitch), centre),
                tls_states={t: libsumo.trafficlight.getRedYellowGreenState(t) for t in tls_ids},
                sim_time=round(step * STEP_LENGTH, 6),
                actors=_actors(libsumo),
            ))
    except DriveError:
        raise
    except Exception as exc:
        raise DriveError(f"SUMO failed while simulating {net_path}: {exc}") from exc
    finally:
        if started:
            libsumo.close()
    return frames

"""The segment's SD map, ``sdmap.json``, as the OpenLane-V2 release ships it (subset_A).

Format (the devkit's ``data/README.md``, "SD Map"): a list of ``{"points": [[x, y], ...],
"category": "road" | "cross_walk" | "side_walk"}``, one entry per polyline, in
``{split}/{segment}/sdmap.json``.

Frame: the **global** frame of the frames' ``pose`` (ego -> global), 2-D, metres. The devkit's
collectors (``collect(..., with_sd_map=True)``, centerline and lane-segment alike) bring it into
each frame's ego frame as ``(points - pose.translation[:2]) @ pose.rotation[:2, :2]`` and clip it
to ``SD_MAP_RANGE`` = x in [-50, 50], y in [-25, 25]; `ego_sdmap` does the same. Our global
frame is SUMO's network frame, as for every other world-frame record.

What each category is drawn from, like an OpenStreetMap way of the road network:

* ``road``: the raw shape of each edge with a lane a car may use (node to node, as netconvert
  built it), taken longest first (then in id order) and left out when the roads already drawn
  cover it to within 0.5 m: the opposite direction of a two-way road (the same line reversed, or the pieces of it
  when one direction is cut at a turn-lane node) is drawn once.
* ``cross_walk``: each crossing's centreline (the SUMO crossing lane), kerb to kerb.
* ``side_walk``: each sidewalk lane's centreline (a pedestrian-only lane of a normal edge), and the
  outline of each walking area (the paved corner a crossing starts from), closed.

Order: roads (longest first), then crossings, then sidewalks (by SUMO id), so the same network gives
the same bytes.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from simdata.files import atomic_write_json, read_json
from simdata.layout import sdmap_path

SD_MAP_CATEGORIES = ("road", "cross_walk", "side_walk")
#: the devkit's ``SD_MAP_RANGE``: (x_min, y_min, x_max, y_max) of the ego-frame crop, metres
SD_MAP_RANGE = (-50.0, -25.0, 50.0, 25.0)
SDMAP_DECIMALS = 3  # millimetres
_SAME_ROAD_TOL = 0.5  # metres: an edge whose raw shape lies this close to the roads drawn is one of them


def _polyline(points) -> np.ndarray:
    """(N, 2) without consecutive repeats."""
    xy = np.asarray(points, dtype=np.float64).reshape(-1, np.asarray(points).shape[-1])[:, :2]
    keep = np.ones(len(xy), dtype=bool)
    keep[1:] = np.linalg.norm(np.diff(xy, axis=0), axis=1) > 1e-6
    return xy[keep]


def _allows_cars(edge) -> bool:
    return any(lane.allows("passenger") for lane in edge.getLanes())


def _pedestrian_only(lane) -> bool:
    return lane.allows("pedestrian") and not lane.allows("passenger")


def sdmap_elements(net) -> list[dict]:
    """The SD map of a sumolib network (``simdata.roadmap.read_net``), global frame.

    Returns:
        ``[{"points": (N, 2) array, "category": str}, ...]`` in the module's order.
    """
    from shapely.geometry import LineString

    roads, crossings, sidewalks, candidates = [], [], [], []
    covered = None  # the roads drawn so far, grown by _SAME_ROAD_TOL
    for edge in sorted(net.getEdges(withInternal=True), key=lambda e: e.getID()):
        function = edge.getFunction()
        if function == "crossing":
            crossings.append(_polyline(edge.getLanes()[0].getShape()))
        elif function == "walkingarea":
            ring = _polyline(edge.getLanes()[0].getShape())
            if len(ring) >= 3:
                sidewalks.append(np.vstack([ring, ring[:1]]) if np.any(ring[0] != ring[-1]) else ring)
        elif function in ("", "normal"):
            for lane in edge.getLanes():
                if _pedestrian_only(lane):
                    sidewalks.append(_polyline(lane.getShape()))
            if not _allows_cars(edge):
                continue
            line = _polyline(edge.getRawShape())
            if len(line) >= 2:
                candidates.append(line)
    # longest first, so a two-way road is drawn whole even where one direction is cut in pieces
    for line in sorted(candidates, key=lambda p: -round(float(np.linalg.norm(np.diff(p, axis=0), axis=1).sum()), 6)):
        geom = LineString(line)
        if covered is not None and geom.difference(covered).length <= _SAME_ROAD_TOL:
            continue  # the other direction of a road already drawn (or a piece of it)
        covered = geom.buffer(_SAME_ROAD_TOL) if covered is None else covered.union(geom.buffer(_SAME_ROAD_TOL))
        roads.append(line)
    out = [{"points": p, "category": c}
           for c, lines in zip(SD_MAP_CATEGORIES, (roads, crossings, sidewalks)) for p in lines if len(p) >= 2]
    return out


def write_sdmap(seg_dir: Path | str, net_path: Path | str) -> Path:
    """Write the SD map of the segment's network ``net_path`` into ``seg_dir`` (atomically)."""
    from simdata.roadmap import read_net

    path = sdmap_path(seg_dir)
    rounded = [(_polyline(np.round(e["points"], SDMAP_DECIMALS)), e["category"])
               for e in sdmap_elements(read_net(Path(net_path)))]
    atomic_write_json(path, [{"points": p, "category": c} for p, c in rounded if len(p) >= 2])
    return path


def read_sdmap(path: Path | str) -> list[dict]:
    """``sdmap.json`` -> ``[{"points": (N, 2) float64, "category": str}]``; ValueError naming the
    file and the entry when it is not the release's layout."""
    data = read_json(path)
    if not isinstance(data, list):
        raise ValueError(f"{path}: expected a list of {{points, category}}, got {type(data).__name__}")  # noqa: TRY004
    out = []
    for i, entry in enumerate(data):
        if not isinstance(entry, dict) or set(entry) != {"points", "category"}:
            raise ValueError(f"{path}: [{i}]: expected {{points, category}}, got "
                             f"{sorted(entry) if isinstance(entry, dict) else type(entry).__name__}")
        if entry["category"] not in SD_MAP_CATEGORIES:
            raise ValueError(f"{path}: [{i}].category: expected one of {SD_MAP_CATEGORIES}, got {entry['category']!r}")
        try:
            points = np.asarray(entry["points"], dtype=np.float64)
        except (TypeError, ValueError):
            points = np.zeros((0, 0))
        if points.ndim != 2 or points.shape[1] != 2 or len(points) < 2 or not np.isfinite(points).all():
            raise ValueError(f"{path}: [{i}].points: expected (N >= 2, 2) finite numbers, got shape {points.shape}")
        out.append({"points": points, "category": entry["category"]})
    return out


def ego_sdmap(elements: list[dict], world_SE3_ego: np.ndarray,
              bev_range: tuple[float, float, float, float] = SD_MAP_RANGE) -> dict[str, list[np.ndarray]]:
    """The SD map of one frame, as the devkit collects it: ``{category: [(N, 2) ego-frame lines]}``.

    Each polyline goes ``(p - t[:2]) @ R[:2, :2]`` with the frame's pose (ego -> global) and is
    clipped to ``bev_range`` (x_min, y_min, x_max, y_max); a line the box cuts into pieces gives one
    entry per piece.

    Args:
        elements: `read_sdmap` or `sdmap_elements` output.
        world_SE3_ego: the frame's pose.
        bev_range: the crop.

    Shape:
        - world_SE3_ego: :math:`(4, 4)`
    """
    from shapely.geometry import LineString, box

    world_SE3_ego = np.asarray(world_SE3_ego, dtype=np.float64)
    if world_SE3_ego.shape != (4, 4):
        raise ValueError(f"ego_sdmap: expected world_SE3_ego (4, 4), got {world_SE3_ego.shape}")
    t, R = world_SE3_ego[:2, 3], world_SE3_ego[:2, :2]
    crop = box(*bev_range)
    out: dict[str, list[np.ndarray]] = {c: [] for c in SD_MAP_CATEGORIES}
    for e in elements:
        clipped = LineString((np.asarray(e["points"], dtype=np.float64) - t) @ R).intersection(crop)
        parts = getattr(clipped, "geoms", [clipped])
        for part in parts:
            if part.geom_type == "LineString" and not part.is_empty:
                out[e["category"]].append(np.asarray(part.coords, dtype=np.float64))
    return out

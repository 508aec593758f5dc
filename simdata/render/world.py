"""The render world of a segment: triangle meshes, each tagged with a semantic class.

``build_world`` assembles the parts from the modules that draw them:

* ``simdata.render.road``: lanes and junctions, paint, crossings, stop lines, kerbs, sidewalks, terrain;
* ``simdata.render.traffic_elements``: light heads, lamps and road signs;
* ``simdata.render.roadside``: set-back buildings and trees;
* ``simdata.render.vehicles``: the per-frame vehicle boxes.

Static geometry is built once per network from the ``RoadMap`` and the SUMO net. Two kinds of
geometry change per frame, with a fixed vertex count so the renderer can update them in place
(``mi.traverse`` + ``params.update()``): the vehicle pools and the lit traffic-light lamps.

All geometry is world frame (SUMO network frame: x east, y north, z up), metres.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import shapely
import trimesh
from scipy.spatial import cKDTree
from shapely.geometry import Polygon
from shapely.ops import unary_union

from simdata.records import AreaCategory, EgoFrame, RoadMap, TEAttribute, TECategory, TrafficElement
from simdata.render.meshes import concat
from simdata.render.road import (
    SIDEWALK_KERB_HEIGHT,
    boundary_bands,
    crosswalks,
    ground,
    markings,
    road_surface,
    sidewalks,
    stop_lines,
)
from simdata.render.roadside import BUILDING_SETBACK, TREE_SETBACK, buildings, trees
from simdata.render.traffic_elements import (
    HOUSING_DEPTH,
    LAMP_RADIANCE,
    lamp_vertices,
    light_parts,
    sign_parts,
)
from simdata.render.vehicles import VEHICLE_COLOURS, VEHICLE_POOLS, vehicle_vertices
from simdata.roadmap import read_net
from simdata.semantics import SemanticClass

COLOURS = {  # linear RGB reflectance
    "road": (0.07, 0.07, 0.075), "junction": (0.075, 0.075, 0.08), "marking": (0.75, 0.75, 0.72),
    "stop_line": (0.78, 0.78, 0.75), "crosswalk": (0.78, 0.78, 0.75), "sidewalk": (0.32, 0.31, 0.29),
    "kerb": (0.4, 0.4, 0.38), "ground": (0.09, 0.17, 0.05), "housing": (0.03, 0.03, 0.03),
    "lamp_off": (0.06, 0.06, 0.06), "pole": (0.28, 0.28, 0.3), "sign_face": (0.03, 0.12, 0.55),
    "sign_back": (0.3, 0.3, 0.32), "arrow": (0.85, 0.85, 0.85), "prohibit": (0.7, 0.03, 0.03),
    "yellow": (0.7, 0.5, 0.05), "foliage": (0.05, 0.14, 0.03),
}


@dataclass(frozen=True)
class Appearance:
    """Per-segment look, drawn from the segment seed by :func:`appearance` (deterministic).

    Attributes:
        sun_azimuth_deg, sun_elevation_deg: sun direction (azimuth from world +x, counter-clockwise).
        sun_irradiance: directional sun (linear RGB); dimmed when overcast.
        sky_radiance: constant environment (linear RGB); greyer when overcast.
        overcast: True for an overcast segment.
        asphalt: road reflectance (grey tone varies per segment).
        marking_wear: 0 (fresh) .. 0.5 (worn): markings darken towards the asphalt.
        vehicle_colours: ``VEHICLE_POOLS`` random car paints.
        building_tone: base facade reflectance.
    """

    sun_azimuth_deg: float = 135.0
    sun_elevation_deg: float = 50.0
    sun_irradiance: tuple = (3.2, 3.0, 2.7)
    sky_radiance: tuple = (0.55, 0.7, 0.95)
    overcast: bool = False
    asphalt: tuple = (0.07, 0.07, 0.075)
    marking_wear: float = 0.0
    vehicle_colours: tuple = VEHICLE_COLOURS * 2
    building_tone: tuple = (0.35, 0.32, 0.3)

    def marking(self, base) -> tuple:
        w = self.marking_wear
        return tuple(float((1 - w) * b + w * a) for b, a in zip(base, self.asphalt))


def appearance(seed: int | None) -> Appearance:
    """The seeded look of a segment (``None``: the fixed default look)."""
    if seed is None:
        return Appearance()
    rng = np.random.default_rng([int(seed) & 0xFFFFFFFF, 0xA77E])
    overcast = bool(rng.random() < 0.3)
    el = float(rng.uniform(15.0, 75.0))
    sun_scale = float(rng.uniform(0.15, 0.35)) if overcast else float(rng.uniform(0.8, 1.2))
    warm = float(rng.uniform(0.0, 0.15)) * (1.0 - el / 90.0)
    sun = tuple(3.1 * sun_scale * f for f in (1.0 + warm, 1.0, 1.0 - 1.5 * warm))
    sky = tuple(float(v) for v in (rng.uniform(0.85, 1.1) * np.array([0.75, 0.78, 0.82])
                                   if overcast else rng.uniform(0.85, 1.15) * np.array([0.5, 0.68, 0.98])))
    g = float(rng.uniform(0.045, 0.12))
    asphalt = (g, g, g * float(rng.uniform(1.0, 1.08)))
    wear = float(rng.uniform(0.0, 0.5)) if rng.random() < 0.5 else 0.0
    hsv = np.column_stack([rng.random(VEHICLE_POOLS), rng.uniform(0.0, 0.9, VEHICLE_POOLS),
                           rng.uniform(0.03, 0.8, VEHICLE_POOLS)])
    cars = tuple(tuple(float(c) for c in _hsv_to_rgb(*row)) for row in hsv)
    b = float(rng.uniform(0.2, 0.5))
    return Appearance(float(rng.uniform(0.0, 360.0)), el, sun, sky, overcast, asphalt, wear, cars,
                      (b, b * float(rng.uniform(0.85, 1.0)), b * float(rng.uniform(0.7, 1.0))))


def _hsv_to_rgb(h: float, s: float, v: float) -> tuple[float, float, float]:
    i = int(h * 6.0) % 6
    f = h * 6.0 - int(h * 6.0)
    p, q, t = v * (1 - s), v * (1 - s * f), v * (1 - s * (1 - f))
    return [(v, t, p), (q, v, p), (p, v, t), (p, q, v), (t, p, v), (v, p, q)][i]


@dataclass
class MeshPart:
    """One mesh of the scene.

    Attributes:
        name: unique shape id (``[a-z0-9_]``).
        semantic: its class.
        vertices: (N, 3) float world coordinates.
        faces: (M, 3) int vertex indices (any winding: materials are two-sided).
        colour: diffuse reflectance (linear RGB).
        emission: area-light radiance (linear RGB), or None.
        dynamic: True when the renderer updates its vertices per frame.
    """

    name: str
    semantic: SemanticClass
    vertices: np.ndarray
    faces: np.ndarray
    colour: tuple[float, float, float]
    emission: tuple[float, float, float] | None = None
    dynamic: bool = False


@dataclass
class World:
    """All meshes of a segment plus what is needed to update the dynamic ones.

    Attributes:
        parts: static and dynamic meshes.
        lights: light heads, in lamp-slot order.
        vehicle_slots: boxes per vehicle pool.
        centre: (3,) a point near the middle of the network (for the sun/ground).
    """

    parts: list[MeshPart]
    lights: tuple[TrafficElement, ...] = ()
    vehicle_slots: int = 0
    centre: np.ndarray = field(default_factory=lambda: np.zeros(3))
    appearance: Appearance = field(default_factory=Appearance)

    def part(self, name: str) -> MeshPart:
        for p in self.parts:
            if p.name == name:
                return p
        raise KeyError(name)

    def frame_vertices(self, ego: EgoFrame) -> dict[str, np.ndarray]:
        """New vertex arrays of every dynamic mesh for one frame (same shapes as the originals)."""
        out = vehicle_vertices(ego.actors, ego.world_SE3_ego[:3, 3], self.vehicle_slots)
        if self.lights:
            out.update(lamp_vertices(self.lights, ego.tls_states))
        return out


def build_world(net_path, roadmap: RoadMap, *, vehicle_slots: int = 16, seed: int | None = None) -> World:
    """All meshes of a network (see the module docstring).

    Args:
        net_path: the SUMO ``.net.xml`` (junction shapes, sidewalks).
        roadmap: its ``RoadMap``.
        vehicle_slots: boxes per vehicle pool (``VEHICLE_POOLS`` pools).
        seed: the segment seed: asphalt tone, marking wear, car paints, lighting, and the placement
            of buildings and trees derive from it alone (``None``: fixed default look, still
            deterministic).
    """
    net = read_net(net_path)
    look = appearance(seed)
    rng = np.random.default_rng([0 if seed is None else int(seed) & 0xFFFFFFFF, 0x5CA7])
    parts: list[MeshPart] = []

    def add(name, cls, mesh, colour, **kw):
        v, f = mesh
        if len(f):
            parts.append(MeshPart(name, cls, np.asarray(v, float), np.asarray(f, np.int64), colour, **kw))

    polys = [Polygon(np.vstack([lane.left_laneline[:, :2], lane.right_laneline[::-1, :2]])).buffer(0)
             for lane in roadmap.lanes]
    road_union = unary_union([p for p in polys if not p.is_empty]) if polys else None

    road = road_surface(roadmap, net)
    add("road", SemanticClass.ROAD, road, look.asphalt)
    dashed, solid, yellow = markings(roadmap)
    add("divider_dashed", SemanticClass.LANE_DIVIDER_DASHED, dashed, look.marking(COLOURS["marking"]))
    add("divider_solid", SemanticClass.LANE_DIVIDER_SOLID, solid, look.marking(COLOURS["marking"]))
    add("divider_yellow", SemanticClass.LANE_DIVIDER_SOLID, yellow, look.marking(COLOURS["yellow"]))
    add("stop_line", SemanticClass.STOP_LINE, stop_lines(roadmap), look.marking(COLOURS["stop_line"]))
    add("crosswalk", SemanticClass.PED_CROSSING, crosswalks(roadmap), look.marking(COLOURS["crosswalk"]))
    boundaries = [shapely.LineString(a.points[:, :2]) for a in roadmap.areas
                  if a.category == AreaCategory.ROAD_BOUNDARY and len(a.points) >= 2]
    tops, kerbs, outer_kerbs = sidewalks(net, road_union, unary_union(boundaries) if boundaries else None)
    add("sidewalk", SemanticClass.SIDEWALK, tops, COLOURS["sidewalk"])
    add("kerb", SemanticClass.ROAD_BOUNDARY, kerbs, COLOURS["kerb"])
    add("kerb_outer", SemanticClass.SIDEWALK, outer_kerbs, COLOURS["kerb"])
    add("curb", SemanticClass.ROAD_BOUNDARY, boundary_bands(roadmap, road_union), COLOURS["kerb"])

    ref = road[0] if len(road[0]) else np.zeros((1, 3))
    if len(tops[0]):
        ref = np.vstack([ref, tops[0] - np.array([0, 0, SIDEWALK_KERB_HEIGHT])])
    add("terrain", SemanticClass.TERRAIN, ground(ref), COLOURS["ground"])
    tree = cKDTree(ref[:, :2])

    def ground_z(p):
        return float(ref[tree.query(np.asarray(p)[:2])[1], 2])

    lights = tuple(te for te in roadmap.traffic_elements if te.category == TECategory.TRAFFIC_LIGHT)
    signs = [te for te in roadmap.traffic_elements if te.category == TECategory.ROAD_SIGN]
    housings, dark, poles, faces, symbols, bars = [], [], [], [], [], []
    for te in lights:
        h, d, p = light_parts(te, road_union, ground_z)
        housings += h
        dark += d
        poles += p
    for te in signs:
        f, s, b, p = sign_parts(te, ground_z)
        faces += f
        symbols += s
        bars += b
        poles += p
    add("light_housing", SemanticClass.TRAFFIC_LIGHT, concat(housings), COLOURS["housing"])
    add("lamp_off", SemanticClass.TRAFFIC_LIGHT, concat(dark), COLOURS["lamp_off"])
    add("sign_panel", SemanticClass.TRAFFIC_SIGN, concat(faces), COLOURS["sign_face"])
    add("sign_symbol", SemanticClass.TRAFFIC_SIGN, concat(symbols), COLOURS["arrow"])
    add("sign_prohibit", SemanticClass.TRAFFIC_SIGN, concat(bars), COLOURS["prohibit"])
    pole_mesh = concat(poles)
    add("pole", SemanticClass.POLE, pole_mesh, COLOURS["pole"])

    free = np.vstack([ref, pole_mesh[0]]) if len(pole_mesh[0]) else ref
    te_xyz = np.array([te.center for te in roadmap.traffic_elements]).reshape(-1, 3)
    if len(te_xyz):
        free = np.vstack([free, te_xyz])
    add("building", SemanticClass.BUILDING, buildings(rng, ref, free, ground_z), look.building_tone)
    add("vegetation", SemanticClass.VEGETATION, trees(rng, ref, free, ground_z), COLOURS["foliage"])

    world = World(parts=parts, lights=lights, vehicle_slots=vehicle_slots, centre=ref.mean(axis=0),
                  appearance=look)
    unit_faces = np.asarray(trimesh.creation.box(extents=(1, 1, 1)).faces)
    box_faces = np.concatenate([unit_faces + 8 * k for k in range(vehicle_slots)])
    empty = EgoFrame(timestamp=0, world_SE3_ego=np.eye(4), tls_states={}, sim_time=0.0)
    for name, verts in world.frame_vertices(empty).items():
        if name.startswith("vehicle_"):
            k = int(name.split("_")[1])
            parts.append(MeshPart(name, SemanticClass.VEHICLE, verts, box_faces, look.vehicle_colours[k],
                                  dynamic=True))
        else:
            colour = TEAttribute[name.split("_")[1].upper()]
            n = len(lights)
            faces_l = np.concatenate([np.array([[0, 1, 2], [0, 2, 3]]) + 4 * k for k in range(n)])
            parts.append(MeshPart(name, SemanticClass.TRAFFIC_LIGHT, verts, faces_l, (0.0, 0.0, 0.0),
                                  emission=LAMP_RADIANCE[colour], dynamic=True))
    return world


__all__ = ["BUILDING_SETBACK", "HOUSING_DEPTH", "TREE_SETBACK", "Appearance", "MeshPart", "World",
           "appearance", "build_world", "lamp_vertices", "vehicle_vertices"]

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

from simdata.appearance import Appearance, appearance
from simdata.records import AreaCategory, EgoFrame, RoadMap, TEAttribute, TECategory, TrafficElement
from simdata.render import textures
from simdata.render.meshes import concat
from simdata.render.road import (
    SIDEWALK_KERB_HEIGHT,
    boundary_bands,
    crosswalks,
    ground,
    junction_areas,
    junction_joints,
    lane_strips_uv,
    markings,
    markings_uv,
    road_surface,
    sidewalks,
    stop_lines,
    xy_uv,
)
from simdata.render.roadside import (
    BUILDING_SETBACK,
    TREE_SETBACK,
    buildings,
    buildings_varied,
    street_lights,
    trees,
    trees_varied,
    walls,
)
from simdata.render.textures import SLAB_TILE_M
from simdata.render.traffic_elements import (
    HOUSING_DEPTH,
    LAMP_RADIANCE,
    lamp_vertices,
    light_parts,
    sign_parts,
)
from simdata.render.vehicles import VEHICLE_MATERIALS, Fleet, parked_meshes, parked_spots, vehicle_vertices
from simdata.roadmap import read_net
from simdata.semantics import SemanticClass

POLYGON_PAINT_TILE_M = 3.0  # worn-paint repeat of stop lines and zebras (world x, y), varied look
COLOURS = {  # linear RGB reflectance
    "road": (0.07, 0.07, 0.075), "junction": (0.075, 0.075, 0.08), "marking": (0.75, 0.75, 0.72),
    "stop_line": (0.78, 0.78, 0.75), "crosswalk": (0.78, 0.78, 0.75), "sidewalk": (0.32, 0.31, 0.29),
    "kerb": (0.4, 0.4, 0.38), "ground": (0.09, 0.17, 0.05), "housing": (0.03, 0.03, 0.03),
    "lamp_off": (0.06, 0.06, 0.06), "pole": (0.28, 0.28, 0.3), "sign_face": (0.03, 0.12, 0.55),
    "sign_back": (0.3, 0.3, 0.32), "arrow": (0.85, 0.85, 0.85), "prohibit": (0.7, 0.03, 0.03),
    "yellow": (0.7, 0.5, 0.05), "foliage": (0.05, 0.14, 0.03),
}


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
        uv: (N, 2) texture coordinates of ``texture``, or None.
        texture: (h, w, 3) float32 linear reflectance over ``uv`` (repeating), or None: ``colour``.
        gloss: GGX roughness of a glossy coat (the wet road); 0 = diffuse.
    """

    name: str
    semantic: SemanticClass
    vertices: np.ndarray
    faces: np.ndarray
    colour: tuple[float, float, float]
    emission: tuple[float, float, float] | None = None
    dynamic: bool = False
    uv: np.ndarray | None = None
    texture: np.ndarray | None = None
    gloss: float = 0.0


@dataclass
class World:
    """All meshes of a segment plus what is needed to update the dynamic ones.

    Attributes:
        parts: static and dynamic meshes.
        lights: light heads, in lamp-slot order.
        vehicle_slots: boxes per vehicle pool.
        centre: (3,) a point near the middle of the network (for the sun/ground).
        appearance: the segment's look.
        fleet: the shaped vehicles of a varied look (None: boxes).
    """

    parts: list[MeshPart]
    lights: tuple[TrafficElement, ...] = ()
    vehicle_slots: int = 0
    centre: np.ndarray = field(default_factory=lambda: np.zeros(3))
    appearance: Appearance = field(default_factory=Appearance)
    fleet: Fleet | None = None

    def part(self, name: str) -> MeshPart:
        for p in self.parts:
            if p.name == name:
                return p
        raise KeyError(name)

    def frame_vertices(self, ego: EgoFrame) -> dict[str, np.ndarray]:
        """New vertex arrays of every dynamic mesh for one frame (same shapes as the originals)."""
        if self.fleet is not None:
            out = self.fleet.vertices(ego.actors, ego.world_SE3_ego[:3, 3])
        else:
            out = vehicle_vertices(ego.actors, ego.world_SE3_ego[:3, 3], self.vehicle_slots)
        if self.lights:
            out.update(lamp_vertices(self.lights, ego.tls_states))
        return out


def build_world(net_path, roadmap: RoadMap, *, vehicle_slots: int = 16, seed: int | None = None,
                look: Appearance | None = None) -> World:
    """All meshes of a network (see the module docstring).

    Args:
        net_path: the SUMO ``.net.xml`` (junction shapes, sidewalks).
        roadmap: its ``RoadMap``.
        vehicle_slots: vehicles per pool (``VEHICLE_POOLS`` pools).
        seed: the segment seed: asphalt tone, marking wear, car paints, lighting, and the placement
            of buildings and trees derive from it alone (``None``: fixed default look, still
            deterministic).
        look: the segment's ``Appearance`` (``simdata.appearance.sample_look``); None: the plain
            look of ``seed``. A varied look adds textures, the wet gloss, shaped and parked
            vehicles, worn paint and the roadside variety (``_varied_*``).
    """
    net = read_net(net_path)
    look = appearance(seed) if look is None else look
    rng = np.random.default_rng([0 if seed is None else int(seed) & 0xFFFFFFFF, 0x5CA7])
    trng = np.random.default_rng([look.texture_seed, 0x7E47])  # textures, shapes (varied look)
    parts: list[MeshPart] = []

    def add(name, cls, mesh, colour, **kw):
        v, f = mesh[0], mesh[1]
        if len(f):
            if len(mesh) > 2 and kw.get("texture") is not None:
                kw["uv"] = np.asarray(mesh[2], np.float64)
            parts.append(MeshPart(name, cls, np.asarray(v, float), np.asarray(f, np.int64), colour, **kw))

    polys = [Polygon(np.vstack([lane.left_laneline[:, :2], lane.right_laneline[::-1, :2]])).buffer(0)
             for lane in roadmap.lanes]
    road_union = unary_union([p for p in polys if not p.is_empty]) if polys else None

    if look.varied:
        road = _varied_road(add, roadmap, net, look, trng)
    else:
        road = road_surface(roadmap, net)
        add("road", SemanticClass.ROAD, road, look.asphalt)
        dashed, solid, yellow = markings(roadmap)
        add("divider_dashed", SemanticClass.LANE_DIVIDER_DASHED, dashed, look.marking(COLOURS["marking"]))
        add("divider_solid", SemanticClass.LANE_DIVIDER_SOLID, solid, look.marking(COLOURS["marking"]))
        add("divider_yellow", SemanticClass.LANE_DIVIDER_SOLID, yellow, look.marking(COLOURS["yellow"]))
    for name, cls, mesh, base in (("stop_line", SemanticClass.STOP_LINE, stop_lines(roadmap), COLOURS["stop_line"]),
                                  ("crosswalk", SemanticClass.PED_CROSSING, crosswalks(roadmap), COLOURS["crosswalk"])):
        if look.varied:  # worn paint, mapped by world x, y
            add(name, cls, (*mesh, xy_uv(mesh[0], POLYGON_PAINT_TILE_M)), base,
                texture=textures.paint(trng, base, look.asphalt, look.marking_wear, size=(128, 128)),
                gloss=look.wet_roughness if look.wet else 0.0)
        else:
            add(name, cls, mesh, look.marking(base))
    boundaries = [shapely.LineString(a.points[:, :2]) for a in roadmap.areas
                  if a.category == AreaCategory.ROAD_BOUNDARY and len(a.points) >= 2]
    tops, kerbs, outer_kerbs = sidewalks(net, road_union, unary_union(boundaries) if boundaries else None)
    if look.varied:
        add("sidewalk", SemanticClass.SIDEWALK, (*tops, xy_uv(tops[0], SLAB_TILE_M)), look.sidewalk_tone,
            texture=textures.concrete(trng, look.sidewalk_tone))
        kerb = look.kerb_tone
    else:
        add("sidewalk", SemanticClass.SIDEWALK, tops, COLOURS["sidewalk"])
        kerb = COLOURS["kerb"]
    add("kerb", SemanticClass.ROAD_BOUNDARY, kerbs, kerb)
    add("kerb_outer", SemanticClass.SIDEWALK, outer_kerbs, kerb)
    add("boundary_band", SemanticClass.ROAD_BOUNDARY, boundary_bands(roadmap, road_union), kerb)

    ref = road[0] if len(road[0]) else np.zeros((1, 3))
    if len(tops[0]):
        ref = np.vstack([ref, tops[0] - np.array([0, 0, SIDEWALK_KERB_HEIGHT])])
    terrain = ground(ref)
    # the varied look's terrain is one tone per segment: a grass texture there cost ~8 % per frame
    add("terrain", SemanticClass.TERRAIN, terrain, look.ground_tone if look.varied else COLOURS["ground"])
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
    if look.varied:
        boundary_pts = [a.points for a in roadmap.areas if a.category == AreaCategory.ROAD_BOUNDARY]
        _varied_roadside(add, look, rng, trng, ref, free, ground_z, boundary_pts, road_union)
        junctions = junction_areas(net)
        keep_clear = np.vstack([pole_mesh[0], te_xyz]) if len(pole_mesh[0]) else te_xyz
        spots = parked_spots(trng, boundary_pts, road_union, _footprint(junctions), roadmap.lanes, keep_clear,
                             look.parked_cars)
        for name, mesh in parked_meshes(spots, trng, 4).items():
            pool = name.removeprefix("parked_")
            colour = look.vehicle_colours[int(pool)] if pool.isdigit() else VEHICLE_MATERIALS[pool]
            add(name, SemanticClass.VEHICLE, mesh, colour)
    else:
        add("building", SemanticClass.BUILDING, buildings(rng, ref, free, ground_z), look.building_tone)
        add("vegetation", SemanticClass.VEGETATION, trees(rng, ref, free, ground_z), COLOURS["foliage"])

    fleet = Fleet(vehicle_slots, look.vehicle_classes, trng) if look.varied else None
    world = World(parts=parts, lights=lights, vehicle_slots=vehicle_slots, centre=ref.mean(axis=0),
                  appearance=look, fleet=fleet)
    unit_faces = np.asarray(trimesh.creation.box(extents=(1, 1, 1)).faces)
    box_faces = np.concatenate([unit_faces + 8 * k for k in range(vehicle_slots)])
    empty = EgoFrame(timestamp=0, world_SE3_ego=np.eye(4), tls_states={}, sim_time=0.0)
    for name, verts in world.frame_vertices(empty).items():
        if fleet is not None and name in fleet.meshes:
            kind = name.removeprefix("vehicle_")
            colour = look.vehicle_colours[int(kind)] if kind.isdigit() else VEHICLE_MATERIALS[kind]
            parts.append(MeshPart(name, SemanticClass.VEHICLE, verts, fleet.meshes[name][1], colour, dynamic=True))
        elif name.startswith("vehicle_"):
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


# --------------------------------------------------------------------------- varied look


def _footprint(mesh):
    """shapely union of a mesh's triangles (world xy), or None when it has none."""
    v, f = mesh
    if not len(f):
        return None
    tri = shapely.polygons(np.asarray(v)[np.asarray(f)][:, :, :2])
    return unary_union(tri[shapely.area(tri) > 1e-9])


def _varied_road(add, roadmap: RoadMap, net, look: Appearance, trng):
    """Textured lanes and junctions (wet: glossy and darker), joints, worn paint with missing
    dashes (wet: glossy too); returns the road mesh (the reference points of the terrain)."""
    wet = 0.6 if look.wet else 1.0
    tone = tuple(c * wet for c in look.asphalt)
    gloss = look.wet_roughness if look.wet else 0.0
    lanes, internal = lane_strips_uv(roadmap, textures.LANE_TILE_M)
    area = concat([internal, junction_areas(net)])
    add("road", SemanticClass.ROAD, lanes, tone, texture=textures.asphalt_lane(trng, tone, look.asphalt_texture),
        gloss=gloss)
    add("junction", SemanticClass.ROAD, (*area, xy_uv(area[0], textures.AREA_TILE_M)), tone,
        texture=textures.asphalt_area(trng, tone, look.asphalt_texture), gloss=gloss)
    add("road_joint", SemanticClass.ROAD, junction_joints(net), tuple(c * 0.55 for c in tone))
    paint = markings_uv(roadmap, trng, look.dash_missing, textures.PAINT_TILE_M)
    white, yellow = COLOURS["marking"], COLOURS["yellow"]
    for name, key, cls, base, wear in (
            ("divider_dashed", "dashed", SemanticClass.LANE_DIVIDER_DASHED, white, look.marking_wear),
            ("divider_dashed_gone", "dashed_gone", SemanticClass.LANE_DIVIDER_DASHED, white, 0.92),
            ("divider_solid", "solid", SemanticClass.LANE_DIVIDER_SOLID, white, look.marking_wear),
            ("divider_yellow", "yellow", SemanticClass.LANE_DIVIDER_SOLID, yellow, look.marking_wear)):
        add(name, cls, paint[key], base, texture=textures.paint(trng, base, tone, wear), gloss=gloss)
    return concat([lanes[:2], area])


def _varied_roadside(add, look: Appearance, rng, trng, ref, free, ground_z, boundary_pts, road_union) -> None:
    """Buildings of several shapes and tones, three kinds of vegetation (at the plain look's spots:
    ``rng`` draws what the plain look draws), street lights, walls."""
    for k, mesh in enumerate(buildings_varied(rng, trng, ref, free, ground_z, len(look.building_tones))):
        add(f"building_{k}", SemanticClass.BUILDING, mesh, look.building_tones[k])
    trunks, crowns = trees_varied(rng, trng, ref, free, ground_z, len(look.foliage_tones))
    add("vegetation_trunks", SemanticClass.VEGETATION, trunks, (0.08, 0.06, 0.04))
    for k, mesh in enumerate(crowns):
        add(f"vegetation_{k}", SemanticClass.VEGETATION, mesh, look.foliage_tones[k])
    add("street_lights", SemanticClass.POLE, street_lights(trng, boundary_pts, road_union, ground_z), COLOURS["pole"])
    add("walls", SemanticClass.BUILDING, walls(trng, boundary_pts, road_union), look.building_tones[-1])


__all__ = ["BUILDING_SETBACK", "HOUSING_DEPTH", "TREE_SETBACK", "Appearance", "MeshPart", "World",
           "appearance", "build_world", "lamp_vertices", "vehicle_vertices"]

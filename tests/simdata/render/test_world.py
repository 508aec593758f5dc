"""The render world: classes, marking geometry, scenery set-backs, TE visibility, tiny render."""

import numpy as np
import pytest
from scipy.spatial import cKDTree

from simdata.geometry import inverse_se3
from simdata.render.renderer import Renderer
from simdata.render.world import BUILDING_SETBACK, TREE_SETBACK, build_world
from simdata.rig import Rig
from simdata.roadmap.paint import DASH_OFF, DASH_ON, marking_lines
from simdata.semantics import SemanticClass, semantic_classes

from .test_render import with_actors

CLASSES = ["sky", "road", "lane_divider_dashed", "lane_divider_solid", "road_boundary", "ped_crossing",
           "stop_line", "sidewalk", "terrain", "vehicle", "traffic_light", "traffic_sign", "building",
           "vegetation", "pole"]


def test_semantic_classes_are_the_documented_table():
    assert list(semantic_classes()) == CLASSES
    assert list(semantic_classes().values()) == list(range(len(CLASSES)))


def test_dashes_are_3m_on_6m_off_and_opposite_directions_get_double_yellow(tiny_scene):
    lines = marking_lines(tiny_scene.roadmap)
    assert lines["double_yellow"] and len(lines["double_yellow"]) % 2 == 0
    assert lines["solid_white"]
    for piece in lines["dashed_white"]:
        assert np.linalg.norm(np.diff(piece, axis=0), axis=1).sum() <= DASH_ON + 0.3
    assert DASH_ON == 3.0 and DASH_OFF == 6.0


def test_world_has_every_scenery_class_set_back_from_the_road(tiny_scene):
    world = build_world(tiny_scene.net_path, tiny_scene.roadmap, seed=5)
    classes = {p.semantic for p in world.parts}
    assert {SemanticClass.BUILDING, SemanticClass.VEGETATION, SemanticClass.TERRAIN,
            SemanticClass.ROAD_BOUNDARY, SemanticClass.POLE, SemanticClass.LANE_DIVIDER_SOLID} <= classes
    road = cKDTree(world.part("road").vertices[:, :2])
    for name, setback in (("building", BUILDING_SETBACK), ("vegetation", TREE_SETBACK)):
        d, _ = road.query(world.part(name).vertices[:, :2])
        assert d.min() > setback - 4.0, (name, d.min())  # road vertices are a few metres apart


@pytest.fixture(scope="module")
def tiny_renderers(tiny_scene):
    """The suite's tiny render: 6 cameras at 96 x 54, 1 spp, two renderers with one seed and one other."""
    mk = [Renderer(build_world(tiny_scene.net_path, tiny_scene.roadmap, seed=s), Rig.nuscenes(96, 54), spp=1,
                   max_depth=2, threads=2) for s in (11, 11, 12)]
    return mk


@pytest.mark.parametrize(("preset", "seed"), [("crossroad", 0), ("crossroad", 7), ("t_junction", 7)])
def test_kerbs_bands_and_sidewalks_never_reach_into_a_lane(preset, seed, tmp_path):
    """At junction corners too (the junction outline and the lane shapes differ there): no vertex of a
    kerb, boundary band or sidewalk lies inside a lane (road lanes and connectors alike, 0.2 m in from
    its edges), and no band or sidewalk top covers any of that, so what is seen of a lane's middle is
    road or paint; a kerb pixel under a projected centerline point is a nearer kerb hiding it. (A
    sidewalk top may overlap a lane's outer 5 cm: SUMO's sidewalk beside a taper, clipped
    only where the overlap is more than slivers.)"""
    import shapely
    from shapely.geometry import Polygon
    from shapely.ops import unary_union

    from simdata import config
    from simdata.network import build_network
    from simdata.roadmap import extract_roadmap

    params = config.sample_segment(config.load_scene(preset), np.random.default_rng(seed))
    net_path = build_network(params, tmp_path)
    roadmap = extract_roadmap(net_path)
    world = build_world(net_path, roadmap, seed=seed)
    lanes = unary_union([Polygon(np.vstack([lane.left_laneline[:, :2], lane.right_laneline[::-1, :2]])).buffer(0)
                         for lane in roadmap.lanes])
    inner = lanes.buffer(-0.2)
    raised = [p for p in world.parts if p.semantic in (SemanticClass.ROAD_BOUNDARY, SemanticClass.SIDEWALK)]
    assert {p.name for p in raised} >= {"kerb", "boundary_band", "sidewalk"}
    for part in raised:
        inside = shapely.contains_xy(inner, part.vertices[:, 0], part.vertices[:, 1])
        assert not inside.any(), (part.name, part.vertices[inside][:3])
        tris = [Polygon(t) for t in part.vertices[part.faces][:, :, :2]]
        cover = unary_union([t for t in tris if t.area > 1e-6])
        assert cover.intersection(inner).area < 1e-3, part.name


def test_tiny_render_same_seed_same_bytes(tiny_renderers, tiny_scene):
    ego = tiny_scene.frames[1]
    a, b, c = (r.render(ego) for r in tiny_renderers)
    assert len(a) == 6
    for cam in a:
        assert a[cam].rgb.shape == (54, 96, 3)
        assert a[cam].rgb.tobytes() == b[cam].rgb.tobytes(), cam
        assert a[cam].semantic.tobytes() == b[cam].semantic.tobytes(), cam
        assert a[cam].depth.tobytes() == b[cam].depth.tobytes(), cam
    assert any(a[cam].rgb.tobytes() != c[cam].rgb.tobytes() for cam in a)  # another seed, another look


def test_te_visibility_full_when_clear_and_drops_when_a_truck_is_in_front(tiny_scene):
    from simdata.frame import project_traffic_element

    r = Renderer(tiny_scene.world, Rig.nuscenes(640, 360), spp=1, max_depth=1)
    tes = tiny_scene.roadmap.traffic_elements
    for ego in tiny_scene.frames:
        clear = with_actors(ego, np.zeros((0, 7)))
        vis = r.te_visibility(clear, tes)
        big = [te for te in tes if te.id in vis
               and (b := project_traffic_element(te, inverse_se3(ego.world_SE3_ego), r.rig.front)) is not None
               and (b[1] - b[0]).min() >= 4]
        if big:
            break
    assert big, "no traffic element big enough in view"
    te = big[0]
    assert vis[te.id] > 0.9, vis
    # a tall box halfway between the front camera and the element hides it
    cam = r.rig.front
    te_ego = (inverse_se3(ego.world_SE3_ego) @ np.append(te.center, 1.0))[:3]
    mid = 0.5 * (cam.position_ego + te_ego)
    blocker = [mid[0], mid[1], mid[2], 0.5, 6.0, 8.0, 0.0]
    hidden = r.te_visibility(with_actors(ego, [blocker]), tes)
    assert hidden.get(te.id, 0.0) < 0.2, hidden


def test_segment_renderer_async_write_matches_sync(tiny_scene, tmp_path):
    from simdata.config import RenderConfig
    from simdata.render.segment_renderer import SegmentRenderer

    sr = SegmentRenderer(tiny_scene.net_path, tiny_scene.roadmap, Rig.nuscenes(96, 54),
                         RenderConfig(enabled=True, spp=1, max_depth=1), threads=2, seed=3)
    ego = tiny_scene.frames[0]
    images = sr.render_frame(ego)
    sync = sr.write(tmp_path / "a", ego.timestamp, images)
    sr.write_async(tmp_path / "b", ego.timestamp, images)
    written = sr.flush()
    sr.close()
    assert len(written) == len(sync) == 18
    for a, b in zip(sync, written):
        assert a.relative_to(tmp_path / "a") == b.relative_to(tmp_path / "b")
        assert a.read_bytes() == b.read_bytes()
    assert set(sr.te_visibility(ego)) <= {te.id for te in tiny_scene.roadmap.traffic_elements}

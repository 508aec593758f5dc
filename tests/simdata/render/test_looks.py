"""The [appearance] looks: config, per-segment sampling, the varied world, post-processing, and
labels that stay exact (GT on road, solid lanelines on paint) under every look."""

import dataclasses

import numpy as np
import pytest

from simdata import config
from simdata.appearance import CameraEffects, appearance, sample_look
from simdata.bev_raster import world_footprints
from simdata.geometry import inverse_se3, resample_polyline, transform_points
from simdata.render import post
from simdata.render.renderer import Renderer
from simdata.render.vehicles import PARK_Z, VEHICLE_SIZES, Fleet, vehicle_template
from simdata.render.world import build_world
from simdata.rig import Rig
from simdata.roadmap.paint import marking_lines
from simdata.semantics import ROAD_SURFACE_CLASSES, SemanticClass

from .test_render import with_actors

LOOKS = ("plain", "randomised", "heldout")
CAMS = tuple(c.name for c in Rig.nuscenes(64, 36).cameras)


def _preset(tmp_path, appearance_toml: str):
    path = tmp_path / "p.toml"
    path.write_text((config.SCENES_DIR / "tiny.toml").read_text() + "\n[appearance]\n" + appearance_toml)
    return path


# --------------------------------------------------------------------------- config


def test_every_shipped_preset_is_plain_and_the_looks_load():
    for path in sorted(config.SCENES_DIR.glob("*.toml")):
        assert config.load_scene(path).appearance.plain, path.name
    assert set(config.look_names()) >= set(LOOKS)
    rand, held = config.load_look("randomised"), config.load_look("heldout")
    assert not rand.plain and rand.look == "randomised"
    # the held-out look lies outside the training ranges where it matters
    assert held.hour.low > rand.hour.high and held.wet == 1.0 and rand.wet == 0.0
    assert held.vehicle_palette.options == ("vivid",) and rand.vehicle_palette.options == ("realistic",)
    assert held.haze.low > rand.haze.high and held.jpeg_quality.high < rand.jpeg_quality.low


def test_preset_keys_override_the_look_file(tmp_path):
    cfg = config.load_scene(_preset(tmp_path, 'look = "randomised"\nwet = 0.5\nhaze = [0.001, 0.002]\n'))
    assert cfg.appearance.wet == 0.5 and cfg.appearance.haze == config.Range(0.001, 0.002)
    assert cfg.appearance.hour == config.load_look("randomised").hour


@pytest.mark.parametrize(("body", "message"), [
    ('look = "sunny"', 'appearance.look: expected one of plain, '),
    ('look = "plain"\nwet = 1.0', "appearance.wet: only used with a named look"),
    ('look = "randomised"\nwet = 2.0', "appearance.wet: expected true, false or a probability in [0, 1], got 2.0"),
    ('look = "randomised"\nvehicle_palette = "neon"', "appearance.vehicle_palette: expected one of realistic, vivid"),
    ('look = "randomised"\nfog = 1', "unknown key appearance.fog"),
])
def test_appearance_errors_name_the_file_key_and_expected_value(tmp_path, body, message):
    with pytest.raises(config.ConfigError) as err:
        config.load_scene(_preset(tmp_path, body + "\n"))
    assert str(err.value).startswith(str(tmp_path / "p.toml")) and message in str(err.value), str(err.value)


# --------------------------------------------------------------------------- post-processing


def test_post_plain_is_srgb_and_the_effects_do_what_they_say():
    rng = np.random.default_rng(0)
    linear = rng.uniform(0.05, 0.6, (36, 64, 3)).astype(np.float32)
    depth = np.full((36, 64), 20.0, np.float32)
    depth[:, :32] = 200.0
    plain = appearance(3)
    assert np.array_equal(post.finish(linear, depth, plain, "CAM_FRONT", 1), post.linear_to_srgb8(linear))
    hazed = post.haze(linear, depth, 0.02, (0.5, 0.5, 0.5))
    assert np.abs(hazed[:, :32] - 0.5).mean() < np.abs(hazed[:, 32:] - 0.5).mean()  # far pixels fade more
    v = post.vignette(36, 64, 0.4)
    assert v[0, 0] < v[18, 32] and v[18, 32] == pytest.approx(1.0, abs=0.01)
    look = dataclasses.replace(sample_look(config.load_look("randomised"), 3, CAMS), haze=0.0,
                               cameras=(("CAM_FRONT", CameraEffects(exposure_ev=1.0, noise=2.0)),))
    a, b = (post.finish(linear, depth, look, "CAM_FRONT", 7) for _ in range(2))
    assert np.array_equal(a, b)  # the noise is seeded
    assert not np.array_equal(a, post.finish(linear, depth, look, "CAM_FRONT", 8))
    assert a.astype(float).mean() > post.linear_to_srgb8(linear).astype(float).mean() + 20  # +1 EV


# --------------------------------------------------------------------------- the varied world


def test_vehicle_templates_have_their_class_sizes():
    rng = np.random.default_rng(0)
    for kind, ((l0, l1), (w0, w1), (h0, h1)) in VEHICLE_SIZES.items():
        parts = vehicle_template(kind, rng)
        v = np.concatenate([m[0] for m in parts.values()])
        size = v.max(axis=0) - v.min(axis=0)
        assert l0 - 0.1 <= size[0] <= l1 + 0.1 and w0 - 0.1 <= size[1] <= w1 + 0.1 and h0 - 0.1 <= size[2] <= h1 + 0.1
        assert {"body", "glass", "tyre", "light_front", "light_rear"} <= set(parts)


def test_fleet_follows_the_actors_with_fixed_vertex_counts():
    fleet = Fleet(4, (("car", 1.0), ("bus", 1.0)), np.random.default_rng(1))
    none = fleet.vertices(np.zeros((0, 7)), np.zeros(3))
    assert all((v[:, 2] < PARK_Z / 2).all() for v in none.values())
    actors = np.array([[10.0, 5.0, 0.75, 4.5, 1.8, 1.5, 0.3], [-20.0, 0.0, 0.75, 4.5, 1.8, 1.5, 2.0]])
    one = fleet.vertices(actors, np.zeros(3))
    assert {k: v.shape for k, v in one.items()} == {k: v.shape for k, v in none.items()}
    body = one["vehicle_0"][one["vehicle_0"][:, 2] > PARK_Z / 2]  # actor 0 -> pool 0, slot 0
    assert np.allclose(body[:, :2].mean(axis=0), [10.0, 5.0], atol=1.5) and body[:, 2].min() >= 0.0 - 1e-9


@pytest.fixture(scope="module")
def worlds(tiny_scene):
    out = {}
    for name in LOOKS:
        look = None if name == "plain" else sample_look(config.load_look(name), 21, CAMS)
        out[name] = build_world(tiny_scene.net_path, tiny_scene.roadmap, seed=21, look=look)
    return out


def test_varied_world_keeps_the_marking_geometry_exact(worlds):
    """Worn and missing paint is still paint in the labels: the BEV footprints of every marking
    class are the same under every look."""
    ref = world_footprints(worlds["plain"])
    classes = {p.semantic for p in worlds["plain"].parts if not p.dynamic}
    for name in LOOKS[1:]:
        w = worlds[name]
        assert {p.semantic for p in w.parts if not p.dynamic} >= classes
        assert any(p.texture is not None for p in w.parts) and any(p.name.startswith("vehicle_glass") for p in w.parts)
        fp = world_footprints(w)
        assert set(fp) == set(ref)
        for ch in ref:
            assert fp[ch].symmetric_difference(ref[ch]).area < 1e-3 * max(ref[ch].area, 1.0), (name, ch)
    assert any(p.gloss > 0 for p in worlds["heldout"].parts if p.semantic == SemanticClass.ROAD)  # wet


@pytest.fixture(scope="module")
def look_renders(tiny_scene, worlds):
    """CAM_FRONT at 320x180, 4 spp, under every look, one frame without traffic; and a re-render."""
    ego = with_actors(tiny_scene.frames[0], np.zeros((0, 7)))
    out = {}
    for name, world in worlds.items():
        r = Renderer(world, Rig.nuscenes(320, 180), spp=4, max_depth=2, threads=2)
        out[name] = (r, r.render(ego))
    return ego, out


def test_same_seed_same_bytes_under_every_look(look_renders):
    ego, out = look_renders
    for name, (r, first) in out.items():
        again = r.render(ego)
        for cam in first:
            assert first[cam].rgb.tobytes() == again[cam].rgb.tobytes(), (name, cam)


def worlds_wet(renderer) -> bool:
    return bool(renderer.world.appearance.wet)


@pytest.mark.parametrize("name", LOOKS)
def test_gt_lands_on_road_and_solid_lanelines_on_paint(look_renders, tiny_scene, name):
    """Under every look: centerline points ahead project onto road classes (>= 95 %), and points of
    the solid lanelines onto lane_divider_solid pixels (>= 80 %, a 0.15 m line is 1-4 px wide
    here), whose RGB is on average brighter than the road beside them (the paint is seen; on a
    dry road at nearly every point; worn, wet paint at dusk is faint at about half of them)."""
    ego, out = look_renders
    r, images = out[name]
    im = images["CAM_FRONT"]
    cam = r.rig.front
    to_ego = inverse_se3(ego.world_SE3_ego)

    def pixels(polylines, x_max):
        """Pixels of the points the camera sees (the rendered depth reaches them: a wall or a
        parked car in front hides a point under one look and not another)."""
        pts = np.concatenate([transform_points(to_ego, resample_polyline(p, 200)) for p in polylines])
        pts = pts[(pts[:, 0] > 5) & (pts[:, 0] < x_max) & (np.abs(pts[:, 1]) < 8)]
        uv, z = cam.project(pts)
        ok = (z > 0) & (uv[:, 0] >= 0) & (uv[:, 0] < cam.width) & (uv[:, 1] >= 0) & (uv[:, 1] < cam.height)
        uv, z = uv[ok].astype(int), z[ok]
        seen = im.depth[uv[:, 1], uv[:, 0]] > z - (0.3 + 0.03 * z)
        return uv[seen]

    lanes = [lane.centerline for lane in tiny_scene.roadmap.lanes if not lane.is_intersection_or_connector]
    uv = pixels(lanes, 40)
    cls = im.semantic[uv[:, 1], uv[:, 0]]
    cls = cls[~np.isin(cls, [int(SemanticClass.POLE), int(SemanticClass.TRAFFIC_LIGHT), int(SemanticClass.TRAFFIC_SIGN)])]
    assert len(cls) > 50 and np.isin(cls, [int(c) for c in ROAD_SURFACE_CLASSES]).mean() > 0.95, np.bincount(cls)
    solid = marking_lines(tiny_scene.roadmap)["solid_white"]
    uv = pixels(solid, 25)
    assert len(uv) > 30
    on = im.semantic[uv[:, 1], uv[:, 0]] == int(SemanticClass.LANE_DIVIDER_SOLID)
    assert on.mean() >= 0.8, on.mean()
    # the paint is seen: brighter than the road pixels right beside it (same row, within 6 px;
    # local, because a wet road's sky reflection brightens the far road more than the near)
    grey = im.rgb.astype(float).mean(axis=2)
    road = im.semantic == int(SemanticClass.ROAD)
    gains = []
    for u, v in uv[on]:
        lo, hi = max(u - 6, 0), min(u + 7, cam.width)
        beside = grey[v, lo:hi][road[v, lo:hi]]
        if len(beside) >= 3:
            gains.append(grey[v, u] - np.median(beside))
    gains = np.asarray(gains)
    assert len(gains) > 10 and gains.mean() > 3, (len(gains), gains.mean())  # on average, under every look
    if not worlds_wet(r):  # dry: nearly every point is brighter (wet dusk paint, worn, is faint: ~half)
        assert (gains > 0).mean() > 0.9, (gains > 0).mean()


def test_a_randomised_dataset_is_the_same_whatever_the_worker_count(tmp_path):
    """Same seed, same bytes, with 1 or 2 worker processes; the frame files carry each camera's
    effects (a plain look writes none)."""
    import json

    from simdata.generate import GenerateJob, generate

    scene = _preset(tmp_path, 'look = "randomised"\n')
    sums = []
    for workers in (1, 2):
        out = tmp_path / f"w{workers}"
        generate(GenerateJob(scene=str(scene), out=out, split="train", frames=1, segments=2, seed=5,
                             workers=workers), progress=False)
        manifest = json.loads((out / "manifest.json").read_text())
        sums.append({r["segment_id"]: r["files"] for r in manifest["splits"]["train"]["segments"]})
    assert sums[0] == sums[1]
    frame = next(p for p in sorted((tmp_path / "w1" / "train").glob("*/info/*.json")) if "-ls" not in p.name)
    sensor = json.loads(frame.read_text())["sensor"]
    effects = [block["camera_effects"] for block in sensor.values()]
    assert len(effects) == 6 and len({e["exposure_ev"] for e in effects}) == 6
    assert all(70 <= e["jpeg_quality"] <= 95 and e["auto_exposure"] >= 1.0 for e in effects)

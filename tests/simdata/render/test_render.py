"""Rendering with real Mitsuba: calibration proved by projecting ground truth into the images."""

import math
from dataclasses import replace

import cv2
import numpy as np
import pytest

from simdata.frame import project_traffic_element
from simdata.geometry import inverse_se3, resample_polyline, transform_points
from simdata.layout import png16_to_depth
from simdata.records import EgoFrame, TECategory
from simdata.render.io import camera_image_paths, write_camera_images
from simdata.render.overlay import overlay_png
from simdata.render.renderer import Renderer
from simdata.rig import Rig
from simdata.semantics import ROAD_SURFACE_CLASSES, SemanticClass, semantic_classes

W, H = 320, 180  # the size tests/simdata/render/conftest.py renders at


def with_actors(ego: EgoFrame, boxes_ego) -> EgoFrame:
    """``ego`` with its actors replaced by boxes given in the ego frame ``[x, y, z, l, w, h, yaw]``."""
    boxes_ego = np.asarray(boxes_ego, dtype=np.float64).reshape(-1, 7)
    out = boxes_ego.copy()
    R, t = ego.world_SE3_ego[:3, :3], ego.world_SE3_ego[:3, 3]
    out[:, :3] = boxes_ego[:, :3] @ R.T + t
    out[:, 6] = boxes_ego[:, 6] + np.arctan2(R[1, 0], R[0, 0])
    return replace(ego, actors=out)


ROADISH = set(ROAD_SURFACE_CLASSES)


@pytest.fixture(scope="module")
def rendered(tiny_scene):
    """Frame 0 with no other vehicles (nothing occludes the road)."""
    ego = with_actors(tiny_scene.frames[0], np.zeros((0, 7)))
    return ego, tiny_scene.renderer.render(ego)


def test_outputs_have_exact_types_and_ids(rendered, tiny_scene):
    _, out = rendered
    assert list(out) == list(tiny_scene.renderer.rig.names)
    ids = set(semantic_classes().values())
    assert semantic_classes()["sky"] == 0 and semantic_classes()["road"] == int(SemanticClass.ROAD)
    for im in out.values():
        assert im.rgb.shape == (H, W, 3) and im.rgb.dtype == np.uint8
        assert im.semantic.shape == (H, W) and im.semantic.dtype == np.uint8
        assert im.depth.shape == (H, W) and im.depth.dtype == np.float32
        assert set(np.unique(im.semantic).tolist()) <= ids
        assert im.rgb.mean() > 40  # lit, not black
        np.testing.assert_array_equal(im.depth == 0, im.semantic == SemanticClass.SKY)
        assert (im.depth[im.semantic != 0] > 0).all()
        assert (im.semantic == SemanticClass.SKY).any()
    for cam in ("CAM_FRONT", "CAM_BACK"):
        assert np.isin(out[cam].semantic, [int(c) for c in ROADISH]).mean() > 0.1


def test_rgb_sky_matches_semantic_sky(rendered):
    """The path-traced image and the ray-cast labels come from the same camera, pixel for pixel."""
    _, out = rendered
    for cam, im in out.items():
        rgb = im.rgb.astype(int)
        looks_sky = (np.abs(rgb - rgb[im.semantic == 0].mean(axis=0)) <= 3).all(axis=2)
        agree = (looks_sky == (im.semantic == 0)).mean()
        assert agree > 0.985, (cam, agree)


def test_centerlines_ahead_project_onto_road(rendered, tiny_scene):
    ego, out = rendered
    cam = tiny_scene.renderer.rig.front
    ego_SE3_world = inverse_se3(ego.world_SE3_ego)
    # road lanes only: the ego starts before the junction, and a connector's centerline may cut a
    # sidewalk corner, which tests/simdata/render/test_calibration.py scores per camera
    pts = np.concatenate([transform_points(ego_SE3_world, resample_polyline(lane.centerline, 200))
                          for lane in tiny_scene.roadmap.lanes if not lane.is_intersection_or_connector])
    pts = pts[(pts[:, 0] > 4) & (pts[:, 0] < 40) & (np.abs(pts[:, 1]) < 8)]
    uv, z = cam.project(pts)
    inside = (z > 0) & (uv[:, 0] >= 0) & (uv[:, 0] < W) & (uv[:, 1] >= 0) & (uv[:, 1] < H)
    uv = uv[inside]
    assert len(uv) > 50
    cls = out["CAM_FRONT"].semantic[uv[:, 1].astype(int), uv[:, 0].astype(int)]
    # poles and traffic lights standing in front of the road hide it: not ground, not counted
    cls = cls[~np.isin(cls, [int(SemanticClass.POLE), int(SemanticClass.TRAFFIC_LIGHT), int(SemanticClass.TRAFFIC_SIGN)])]
    on_road = np.isin(cls, [int(c) for c in ROADISH]).mean()
    # the same floor as test_calibration.py: near the junction a few points meet the kerb corner
    assert on_road > 0.95, np.bincount(cls, minlength=15)


def test_depth_is_camera_z_of_the_ground(rendered, tiny_scene):
    """Road pixels: depth equals the z of the pixel-centre ray's intersection with the road plane."""
    ego, out = rendered
    ego_SE3_world = inverse_se3(ego.world_SE3_ego)
    near = np.concatenate([transform_points(ego_SE3_world, lane.centerline) for lane in tiny_scene.roadmap.lanes])
    near = near[np.linalg.norm(near[:, :2], axis=1) < 40]
    A = np.column_stack([near[:, 0], near[:, 1], np.ones(len(near))])
    a, b, c = np.linalg.lstsq(A, near[:, 2], rcond=None)[0]  # road plane z = a x + b y + c (ego)
    normal, offset = np.array([-a, -b, 1.0]), c
    for name in ("CAM_FRONT", "CAM_BACK", "CAM_FRONT_LEFT"):
        cam = tiny_scene.renderer.rig.camera(name)
        im = out[name]
        rows, cols = np.nonzero(np.isin(im.semantic, [int(SemanticClass.ROAD)]) & (im.depth < 30))
        rays_cam = np.column_stack([cols + 0.5, rows + 0.5, np.ones(len(rows))]) @ np.linalg.inv(cam.K).T
        R, t = cam.ego_SE3_cam[:3, :3], cam.ego_SE3_cam[:3, 3]
        d_ego = rays_cam @ R.T  # direction with camera z = 1
        s = (offset - normal @ t) / (d_ego @ normal)  # = camera z of the hit
        rel = np.abs(im.depth[rows, cols] - s) / s
        assert len(rel) > 100
        assert np.median(rel) < 0.005 and np.quantile(rel, 0.95) < 0.03, (name, np.median(rel), rel.max())


def test_projected_ground_points_have_matching_depth(rendered, tiny_scene):
    ego, out = rendered
    cam = tiny_scene.renderer.rig.front
    ego_SE3_world = inverse_se3(ego.world_SE3_ego)
    pts = np.concatenate([transform_points(ego_SE3_world, resample_polyline(lane.centerline, 100))
                          for lane in tiny_scene.roadmap.lanes])
    pts = pts[(pts[:, 0] > 5) & (pts[:, 0] < 15) & (np.abs(pts[:, 1]) < 4)]
    uv, z = cam.project(pts)
    inside = (uv[:, 0] >= 0) & (uv[:, 0] < W) & (uv[:, 1] >= 0) & (uv[:, 1] < H)
    uv, z = uv[inside], z[inside]
    depth = out["CAM_FRONT"].depth[uv[:, 1].astype(int), uv[:, 0].astype(int)]
    assert len(z) > 5
    np.testing.assert_allclose(depth, z, rtol=0.06)


def test_traffic_element_boxes_cover_their_pixels(tiny_scene):
    """Every GT box of a light / sign seen in CAM_FRONT is filled with that class's pixels.

    Rendered at 640 x 360 through ``resolution_scale`` 0.5 of a 1280 x 720 rig (lights are
    0.4 m wide: a few pixels at 30 m), so the scaled rig's K is checked too.
    """
    renderer = Renderer(tiny_scene.world, Rig.nuscenes(1280, 720), spp=1, max_depth=1, resolution_scale=0.5)
    cam = renderer.rig.front
    assert (cam.width, cam.height) == (640, 360) and cam.K[0, 2] == 320 and cam.K[1, 2] == 180
    checked = {TECategory.TRAFFIC_LIGHT: 0, TECategory.ROAD_SIGN: 0}
    for ego in tiny_scene.frames:
        ego = with_actors(ego, np.zeros((0, 7)))
        boxes = [(te, project_traffic_element(te, inverse_se3(ego.world_SE3_ego), cam))
                 for te in tiny_scene.roadmap.traffic_elements]
        boxes = [(te, b) for te, b in boxes if b is not None and (b[1] - b[0]).min() >= 4]
        if not boxes or min(checked.values()) >= 2:
            continue
        sem = renderer.render(ego, rgb=False)["CAM_FRONT"].semantic
        for te, b in boxes:
            want = SemanticClass.TRAFFIC_LIGHT if te.category == TECategory.TRAFFIC_LIGHT \
                else SemanticClass.TRAFFIC_SIGN
            c0, r0 = np.ceil(b[0] - 0.5).astype(int)
            c1, r1 = np.floor(b[1] - 0.5).astype(int)  # pixels whose centre is inside the box
            patch = sem[r0:r1 + 1, c0:c1 + 1]
            assert (patch == want).mean() > 0.8, (te.id, b, np.bincount(patch.ravel(), minlength=15))
            checked[te.category] += 1
    assert min(checked.values()) >= 1, checked


def _blob(sem, cls=SemanticClass.VEHICLE):
    rows, cols = np.nonzero(sem == cls)
    return rows, cols


def _box_corners_ego(box):
    x, y, z, ln, w, h, yaw = box
    c, s = math.cos(yaw), math.sin(yaw)
    out = []
    for dx in (-ln / 2, ln / 2):
        for dy in (-w / 2, w / 2):
            for dz in (-h / 2, h / 2):
                out.append([x + c * dx - s * dy, y + s * dx + c * dy, z + dz])
    return np.array(out)


@pytest.mark.parametrize("cam_index", range(6))
def test_box_silhouette_matches_projection_in_every_camera(tiny_scene, cam_index):
    """A box 8 m along a camera's optical axis: its pixels' bounding box is the projected corners' one."""
    rig = tiny_scene.renderer.rig
    cam = rig.cameras[cam_index]
    axis = cam.ego_SE3_cam[:3, 2]
    centre = cam.position_ego + 8.0 * axis
    yaw = math.atan2(axis[1], axis[0])
    box = np.array([centre[0], centre[1], 1.4, 1.2, 1.6, 1.8, yaw])  # floats 0.5 m up
    ego = with_actors(tiny_scene.frames[0], box)
    out = tiny_scene.renderer.render(ego, rgb=False)
    uv, z = cam.project(_box_corners_ego(box))
    assert (z > 0).all()
    rows, cols = _blob(out[cam.name].semantic)
    assert len(rows) > 50
    # pixel centres inside the silhouette: the extreme ones lie within half a pixel (+ rounding)
    assert cols.min() + 0.5 == pytest.approx(uv[:, 0].min(), abs=1.01)
    assert cols.max() + 0.5 == pytest.approx(uv[:, 0].max(), abs=1.01)
    assert rows.min() + 0.5 == pytest.approx(uv[:, 1].min(), abs=1.01)
    assert rows.max() + 0.5 == pytest.approx(uv[:, 1].max(), abs=1.01)
    depth = out[cam.name].depth[rows, cols]
    assert depth.min() == pytest.approx(z.min(), abs=0.05)  # the near face


def test_left_right_front_back(tiny_scene):
    """An object left of the ego is in the left half of CAM_FRONT and in CAM_FRONT_LEFT; behind: CAM_BACK."""
    base = tiny_scene.frames[0]
    left = tiny_scene.renderer.render(with_actors(base, [[12.0, 4.0, 0.9, 4.0, 1.8, 1.8, 0.0]]), rgb=False)
    _, cols = _blob(left["CAM_FRONT"].semantic)
    assert len(cols) and cols.mean() < W / 2
    assert (left["CAM_FRONT_LEFT"].semantic == SemanticClass.VEHICLE).any()
    assert not (left["CAM_FRONT_RIGHT"].semantic == SemanticClass.VEHICLE).any()
    right = tiny_scene.renderer.render(with_actors(base, [[12.0, -4.0, 0.9, 4.0, 1.8, 1.8, 0.0]]), rgb=False)
    _, cols = _blob(right["CAM_FRONT"].semantic)
    assert len(cols) and cols.mean() > W / 2
    assert (right["CAM_FRONT_RIGHT"].semantic == SemanticClass.VEHICLE).any()
    back = tiny_scene.renderer.render(with_actors(base, [[-12.0, 0.0, 0.9, 4.0, 1.8, 1.8, 0.0]]), rgb=False)
    _, cols = _blob(back["CAM_BACK"].semantic)
    assert len(cols) and abs(cols.mean() - W / 2) < 3
    assert not any((back[c].semantic == SemanticClass.VEHICLE).any() for c in ("CAM_FRONT", "CAM_FRONT_LEFT",
                                                                              "CAM_FRONT_RIGHT"))


def test_lamps_follow_the_tls_state(tiny_scene):
    lights = tiny_scene.world.lights
    assert lights
    world = tiny_scene.world
    from simdata.render.world import lamp_vertices
    te = lights[0]
    for state_char, lit in (("r", "lamp_red"), ("G", "lamp_green"), ("y", "lamp_yellow")):
        verts = lamp_vertices((te,), {te.tls_id: state_char * (max(te.link_indices) + 1)})
        for name, v in verts.items():
            ahead = (v - te.center) @ te.normal
            assert (ahead > 0).all() if name == lit else (ahead < 0).all(), name
    assert world.part("lamp_red").emission is not None


def test_same_frame_renders_byte_identical(tiny_scene):
    r = tiny_scene.renderer
    a = r.render(tiny_scene.frames[1])
    r.render(tiny_scene.frames[2])
    b = r.render(tiny_scene.frames[1])
    for cam in a:
        assert a[cam].rgb.tobytes() == b[cam].rgb.tobytes(), cam
        assert a[cam].semantic.tobytes() == b[cam].semantic.tobytes(), cam
        assert a[cam].depth.tobytes() == b[cam].depth.tobytes(), cam


def test_write_camera_images_roundtrip(rendered, tmp_path):
    ego, out = rendered
    written = write_camera_images(tmp_path, ego.timestamp, out)
    assert len(written) == 3 * len(out)
    assert not list(tmp_path.rglob(".*"))  # no temp files left
    for cam, im in out.items():
        paths = camera_image_paths(tmp_path, ego.timestamp, cam)
        rgb = cv2.imread(str(paths["rgb"]))[..., ::-1]
        assert rgb.shape == im.rgb.shape and np.abs(rgb.astype(int) - im.rgb).mean() < 4
        np.testing.assert_array_equal(cv2.imread(str(paths["semantic"]), cv2.IMREAD_UNCHANGED), im.semantic)
        depth_png = cv2.imread(str(paths["depth"]), cv2.IMREAD_UNCHANGED)
        assert depth_png.dtype == np.uint16
        assert ((depth_png == 0) == (im.semantic == 0)).all()
        near = im.depth < 60
        np.testing.assert_allclose(png16_to_depth(depth_png)[near], im.depth[near], atol=5.1e-4)


def test_overlay_png(rendered, tiny_scene, tmp_path):
    ego, out = rendered
    path = overlay_png(tmp_path / "overlay.png", out["CAM_FRONT"], tiny_scene.roadmap, ego,
                       tiny_scene.renderer.rig.front)
    img = cv2.imread(str(path))
    assert img.shape == (H, 2 * W, 3)

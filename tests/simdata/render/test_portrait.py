"""A rig whose cameras differ in size (subset_A: the portrait ring_front_center beside six
landscape ring cameras): one batch sensor per size, each camera at its own size, and the same
labels as one sensor per camera."""

import numpy as np
import pytest

from simdata.rig import Rig

from .test_render import with_actors


@pytest.fixture(scope="module")
def av2(tiny_scene):
    from simdata.render.renderer import Renderer

    rig = Rig.argoverse2(0.06)  # 93 x 123 portrait front, 123 x 93 ring cameras
    ego = with_actors(tiny_scene.frames[0], np.zeros((0, 7)))
    batch = Renderer(tiny_scene.world, rig, spp=1, max_depth=1, threads=2)
    separate = Renderer(tiny_scene.world, rig, spp=1, max_depth=1, threads=2, layout="separate")
    return rig, ego, batch.render(ego), separate.render(ego), batch


def test_each_camera_at_its_own_size(av2):
    rig, _, images, _, renderer = av2
    assert list(images) == list(rig.names)
    assert len(renderer.scene.sensors()) == 2  # one batch per image size
    for cam in rig.cameras:
        img = images[cam.name]
        assert img.rgb.shape == (cam.height, cam.width, 3) and img.semantic.shape == (cam.height, cam.width)
        assert img.depth.shape == (cam.height, cam.width) and img.depth.dtype == np.float32
    assert images["ring_front_center"].semantic.shape == (123, 93)


def test_batches_match_one_sensor_per_camera(av2):
    rig, _, batch, separate, _ = av2
    for name in rig.names:
        a, b = batch[name], separate[name]
        assert (a.semantic == b.semantic).mean() > 0.995, name  # float32 film positions differ at edges only
        same = (a.semantic == b.semantic) & (a.depth > 0)
        np.testing.assert_allclose(a.depth[same], b.depth[same], rtol=1e-3, atol=1e-3)


def test_portrait_front_camera_sees_the_lanes_where_its_calibration_says(av2, tiny_scene):
    """Road-lane centerline points 4-40 m ahead, projected through the portrait camera's K and
    extrinsic, land on road pixels, at the depth the projection gives (camera z)."""
    from simdata.geometry import inverse_se3, resample_polyline, transform_points
    from simdata.semantics import ROAD_SURFACE_CLASSES, SemanticClass

    rig, ego, images, _, _ = av2
    cam = rig.front
    ego_SE3_world = inverse_se3(ego.world_SE3_ego)
    pts = np.concatenate([transform_points(ego_SE3_world, resample_polyline(lane.centerline, 200))
                          for lane in tiny_scene.roadmap.lanes if not lane.is_intersection_or_connector])
    pts = pts[(pts[:, 0] > 4) & (pts[:, 0] < 40) & (np.abs(pts[:, 1]) < 8)]
    uv, z = cam.project(pts)
    inside = (z > 0) & (uv[:, 0] >= 0) & (uv[:, 0] < cam.width) & (uv[:, 1] >= 0) & (uv[:, 1] < cam.height)
    uv, z = uv[inside], z[inside]
    assert len(uv) > 50
    img = images[cam.name]
    rows, cols = uv[:, 1].astype(int), uv[:, 0].astype(int)
    cls = img.semantic[rows, cols]
    standing = np.isin(cls, [int(SemanticClass.POLE), int(SemanticClass.TRAFFIC_LIGHT), int(SemanticClass.TRAFFIC_SIGN)])
    road = np.isin(cls, [int(c) for c in ROAD_SURFACE_CLASSES])
    assert road[~standing].mean() > 0.9, np.bincount(cls, minlength=15)
    # at 123 px a far pixel spans metres of ground (one pixel row covers 33-38 m at 35 m): compare
    # the depth with the projection's camera z near the car, the median everywhere
    near = road & (z < 15.0)
    assert near.sum() > 10
    np.testing.assert_allclose(img.depth[rows, cols][near], z[near], rtol=0.1)
    assert np.median(np.abs(img.depth[rows, cols][road] / z[road] - 1)) < 0.05

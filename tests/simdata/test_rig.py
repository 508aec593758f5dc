import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from simdata.rig import CAMERA_HEIGHT, Camera, Rig, intrinsics_from_hfov

ORDER = ("CAM_FRONT", "CAM_FRONT_RIGHT", "CAM_FRONT_LEFT", "CAM_BACK", "CAM_BACK_LEFT", "CAM_BACK_RIGHT")
YAWS = {"CAM_FRONT": 0, "CAM_FRONT_LEFT": 55, "CAM_FRONT_RIGHT": -55,
        "CAM_BACK_LEFT": 110, "CAM_BACK_RIGHT": -110, "CAM_BACK": 180}


@pytest.fixture(scope="module")
def rig():
    return Rig.nuscenes()


def _ahead_of(cam: Camera, yaw_deg: float, dist: float, dz: float = 0.0) -> np.ndarray:
    """A point ``dist`` metres from the camera centre along ego yaw ``yaw_deg``."""
    yaw = math.radians(yaw_deg)
    return (cam.position_ego + np.array([dist * math.cos(yaw), dist * math.sin(yaw), dz]))[None]


def test_order_and_sizes(rig):
    assert rig.names == ORDER
    assert rig.cameras[0] is rig.front
    for cam in rig.cameras:
        assert (cam.width, cam.height) == (1600, 900)
    with pytest.raises(KeyError):
        rig.camera("CAM_TOP")


def test_extrinsics_are_rigid_and_right_handed(rig):
    for cam in rig.cameras:
        r = cam.ego_SE3_cam[:3, :3]
        np.testing.assert_allclose(r.T @ r, np.eye(3), atol=1e-12)
        assert np.linalg.det(r) == pytest.approx(1.0)
        # OpenCV: camera y (down) is ego -z; camera z (optical axis) is horizontal at the yaw
        np.testing.assert_allclose(r[:, 1], [0, 0, -1], atol=1e-12)
        yaw = math.radians(YAWS[cam.name])
        np.testing.assert_allclose(r[:, 2], [math.cos(yaw), math.sin(yaw), 0], atol=1e-12)
        assert cam.ego_SE3_cam[2, 3] == pytest.approx(CAMERA_HEIGHT)
        assert np.linalg.norm(cam.ego_SE3_cam[:2, 3]) < 2.0


def test_intrinsics_from_fov(rig):
    front, back = rig.front, rig.camera("CAM_BACK")
    assert front.K[0, 0] == pytest.approx(1266, abs=2)
    assert back.K[0, 0] == pytest.approx(809, abs=2)
    for cam in rig.cameras:
        # fx from the HFOV: the image edge column sees hfov/2 off axis
        hfov = 2 * math.degrees(math.atan(800 / cam.K[0, 0]))
        expected = 90 if cam.name == "CAM_BACK" else 64.5
        assert hfov == pytest.approx(expected, abs=1.0)
        assert cam.K[0, 0] == pytest.approx(cam.K[1, 1])
        assert (cam.K[0, 2], cam.K[1, 2]) == (800, 450)
        # a point at exactly hfov/2 to the left projects to column 0
        uv, _ = cam.project(_ahead_of(cam, YAWS[cam.name] + hfov / 2, 30.0))
        assert uv[0, 0] == pytest.approx(0.0, abs=1e-6)


def test_k_scales_with_image_size():
    small = Rig.nuscenes(800, 450)
    big = Rig.nuscenes()
    for a, b in zip(small.cameras, big.cameras):
        np.testing.assert_allclose(a.K[:2], b.K[:2] / 2)
    np.testing.assert_allclose(intrinsics_from_hfov(90.0, 1600, 900)[0, 0], 800.0)


def test_straight_ahead_lands_at_centre(rig):
    uv, depth = rig.front.project(np.array([[20.0, 0.0, 1.55]]))
    np.testing.assert_allclose(uv[0], [800, 450], atol=1e-9)
    assert depth[0] == pytest.approx(20.0 - 1.70)


@pytest.mark.parametrize("name", ORDER)
def test_each_camera_centre_direction(rig, name):
    cam = rig.camera(name)
    uv, depth = cam.project(_ahead_of(cam, YAWS[name], 40.0))
    np.testing.assert_allclose(uv[0], [800, 450], atol=1e-6)
    assert depth[0] == pytest.approx(40.0)
    # from the ego origin, far away, the parallax of the lever arm is small
    yaw = math.radians(YAWS[name])
    uv, _ = cam.project(np.array([[2000 * math.cos(yaw), 2000 * math.sin(yaw), CAMERA_HEIGHT]]))
    np.testing.assert_allclose(uv[0], [800, 450], atol=1.5)


def test_left_is_left_and_up_is_up(rig):
    cam = rig.front
    uv, _ = cam.project(np.array([[20.0, 3.0, 1.55], [20.0, -3.0, 1.55], [20.0, 0.0, 5.0], [20.0, 0.0, 0.0]]))
    assert uv[0, 0] < 800 < uv[1, 0]  # left of ego -> u < cx
    assert uv[2, 1] < 450 < uv[3, 1]  # above the horizon -> v < cy; the road is below
    # the left camera sees what is to the left of the front camera's view on its right side
    uv, depth = rig.camera("CAM_FRONT_LEFT").project(np.array([[20.0, 8.0, 1.55]]))
    assert depth[0] > 0 and uv[0, 0] > 800


def test_behind_has_negative_depth(rig):
    _, depth = rig.front.project(np.array([[-10.0, 0.0, 1.0]]))
    assert depth[0] < 0
    uv, depth = rig.camera("CAM_BACK").project(np.array([[-10.0, 0.0, 1.55]]))
    assert depth[0] > 0
    np.testing.assert_allclose(uv[0], [800, 450], atol=1e-9)


@given(st.floats(0, 1600), st.floats(0, 900), st.floats(0.5, 200), st.sampled_from(ORDER))
@settings(max_examples=100, deadline=None)
def test_unproject_project_round_trip(u, v, d, name):
    cam = Rig.nuscenes().camera(name)
    points = cam.unproject(np.array([[u, v]]), np.array([d]))
    uv, depth = cam.project(points)
    np.testing.assert_allclose(uv[0], [u, v], atol=1e-6)
    assert depth[0] == pytest.approx(d)


def test_shapes_and_errors(rig):
    uv, depth = rig.front.project(np.zeros((0, 3)))
    assert uv.shape == (0, 2) and depth.shape == (0,)
    with pytest.raises(ValueError, match=r"\(N, 3\)"):
        rig.front.project(np.zeros((3, 2)))
    with pytest.raises(ValueError, match=r"\(N, 2\)"):
        rig.front.unproject(np.zeros((3, 3)), np.zeros(3))


def test_sensor_block(rig):
    block = rig.sensor_block(lambda cam: f"train/seg/image/{cam}/123.jpg")
    assert tuple(block) == ORDER
    entry = block["CAM_FRONT"]
    assert entry["image_path"] == "train/seg/image/CAM_FRONT/123.jpg"
    r, t = np.asarray(entry["extrinsic"]["rotation"]), np.asarray(entry["extrinsic"]["translation"])
    k = np.asarray(entry["intrinsic"]["K"])
    assert r.shape == (3, 3) and t.shape == (3,) and k.shape == (3, 3)
    assert not np.any(entry["intrinsic"]["distortion"])
    # the block alone reproduces the projection: p_cam = R^-1 (p_ego - t), uv = K p_cam / z
    p_ego = np.array([25.0, 2.0, 0.3])
    p_cam = np.linalg.inv(r) @ (p_ego - t)
    uv = (k @ p_cam)[:2] / p_cam[2]
    np.testing.assert_allclose(uv, rig.front.project(p_ego[None])[0][0])


def test_jittered_rig_is_seeded_small_and_renderable():
    import math as _m

    rig = Rig.nuscenes(640, 360)
    assert rig.jittered(np.random.default_rng(0)) is rig  # zero jitter: the nominal rig
    a = rig.jittered(np.random.default_rng(4), rotation_deg=0.5, translation_m=0.02, focal_frac=0.01)
    b = rig.jittered(np.random.default_rng(4), rotation_deg=0.5, translation_m=0.02, focal_frac=0.01)
    for ca, cb, c0 in zip(a.cameras, b.cameras, rig.cameras):
        np.testing.assert_array_equal(ca.ego_SE3_cam, cb.ego_SE3_cam)
        R = ca.ego_SE3_cam[:3, :3]
        np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-12)
        angle = _m.degrees(_m.acos(np.clip((np.trace(c0.ego_SE3_cam[:3, :3].T @ R) - 1) / 2, -1, 1)))
        assert 0 < angle < 3.0
        assert np.linalg.norm(ca.ego_SE3_cam[:3, 3] - c0.ego_SE3_cam[:3, 3]) < 0.2
        assert ca.K[0, 0] == pytest.approx(ca.K[1, 1], rel=1e-9) and ca.K[0, 2] == 320 and ca.K[1, 2] == 180
        assert abs(ca.K[0, 0] / c0.K[0, 0] - 1) <= 0.03 + 1e-12
    block = a.sensor_block(lambda cam: cam)
    np.testing.assert_array_equal(block["CAM_FRONT"]["extrinsic"]["rotation"], a.front.ego_SE3_cam[:3, :3])


def test_rig_config_jitter_keys():
    from simdata import config

    cfg = config.load_scene("default")
    assert cfg.rig.image_size == (640, 360) and cfg.rig.pose_jitter_deg == 0.0
    assert config.load_scene("hd").rig.image_size == (1600, 900)
    rig = cfg.rig.make_rig(np.random.default_rng(0))
    assert (rig.front.width, rig.front.height) == (640, 360)


# --------------------------------------------------------------------------- subset_A (Argoverse 2)
AV2_ORDER = ("ring_front_center", "ring_front_left", "ring_front_right", "ring_rear_left", "ring_rear_right",
             "ring_side_left", "ring_side_right")
#: yaw (degrees, positive left) of each ring camera's optical axis in the published calibration
AV2_YAWS = {"ring_front_center": 0.0, "ring_front_left": 44.9, "ring_front_right": -45.0, "ring_rear_left": 153.1,
            "ring_rear_right": -152.8, "ring_side_left": 99.2, "ring_side_right": -98.9}


def test_av2_rig_layout_sizes_and_order():
    from simdata.rig import Rig

    rig = Rig.argoverse2()
    assert rig.names == AV2_ORDER and rig.front is rig.cameras[0]
    assert (rig.front.width, rig.front.height) == (1550, 2048)  # portrait
    for cam in rig.cameras[1:]:
        assert (cam.width, cam.height) == (2048, 1550)
        hfov = 2 * math.degrees(math.atan(cam.width / 2 / cam.K[0, 0]))
        assert hfov == pytest.approx(62.5, abs=0.5)  # Argoverse 2 ring cameras, fx ~ 1687 px
    for cam in rig.cameras:
        assert (cam.K[0, 2], cam.K[1, 2]) == (cam.width / 2, cam.height / 2) and cam.K[0, 0] == cam.K[1, 1]
        r = cam.ego_SE3_cam[:3, :3]
        np.testing.assert_allclose(r.T @ r, np.eye(3), atol=1e-12)
        assert np.linalg.det(r) == pytest.approx(1.0)
        forward = r[:, 2]
        assert math.degrees(math.atan2(forward[1], forward[0])) == pytest.approx(AV2_YAWS[cam.name], abs=0.2)
        assert -0.06 < forward[2] <= 1e-12  # level or pitched down by at most ~3.4 degrees
        assert abs(r[2, 0]) < 1e-12  # no roll: the image x axis stays horizontal
        assert 1.3 < cam.ego_SE3_cam[2, 3] < 1.5
    # a point straight ahead projects to the centre column of the portrait front camera
    uv, depth = rig.front.project(np.array([[30.0, rig.front.position_ego[1], rig.front.position_ego[2]]]))
    assert depth[0] > 0 and uv[0, 0] == pytest.approx(775.0, abs=1e-6)


def test_av2_rig_scales_with_the_preset_size():
    from simdata.rig import Rig

    rig = Rig.named("av2", (640, 360))  # the presets' size: 0.4 of nuScenes' 1600 x 900
    assert (rig.front.width, rig.front.height) == (620, 819)
    assert {(c.width, c.height) for c in rig.cameras[1:]} == {(819, 620)}
    full = Rig.argoverse2()
    for small, big in zip(rig.cameras, full.cameras):
        assert small.K[0, 0] == pytest.approx(big.K[0, 0] * small.width / big.width)
        np.testing.assert_array_equal(small.ego_SE3_cam, big.ego_SE3_cam)
    assert Rig.named("nuscenes", (640, 360)).names == ORDER
    with pytest.raises(ValueError, match="Rig.named"):
        Rig.named("kitti")


def test_subset_picks_the_rig():
    from simdata import config
    from simdata.rig import subset_rig_name

    assert subset_rig_name("subset_A", "nuscenes") == "av2"
    assert subset_rig_name("subset_B", "av2") == "nuscenes"
    assert subset_rig_name("mine", "av2") == "av2"
    cfg = config.load_scene("tiny")
    assert cfg.rig.make_rig(cameras="av2").names == AV2_ORDER
    assert cfg.rig.make_rig().names == ORDER

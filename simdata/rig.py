"""The camera rigs of the two OpenLane-V2 subsets: nuScenes' six cameras (subset_B) and
Argoverse 2's seven ring cameras (subset_A).

Frames:
    * ego: x forward, y left, z up (origin: see :mod:`simdata.drive`).
    * camera: OpenCV, x right, y down, z forward (optical axis).

``Camera.ego_SE3_cam`` is exactly the OpenLane-V2 ``extrinsic`` (camera -> ego), so
``p_cam = R^-1 (p_ego - t)`` and ``uv = (K p_cam)[:2] / z``.

Image coordinates are continuous: pixel ``(col, row)`` covers ``[col, col+1) x [row, row+1)``
and its centre is ``(col + 0.5, row + 0.5)``. The principal point is the image centre,
``(W/2, H/2)``; a renderer must place its optical axis there.

The front camera (the one traffic elements are boxed in) comes first in either rig:
``CAM_FRONT`` (subset_B) or ``ring_front_center`` (subset_A, portrait).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from simdata.geometry import inverse_se3, se3, transform_points

#: Reference image size the nuScenes intrinsics refer to.
REFERENCE_SIZE = (1600, 900)
#: Horizontal FOV (degrees) at the reference size: fx = 800 / tan(hfov / 2).
HFOV_DEG = {"standard": 64.56, "CAM_BACK": 89.33}  # fx ~ 1266.0 and ~ 809.2 at 1600 px
#: Camera height above the ego origin (ground), metres.
CAMERA_HEIGHT = 1.55

# name -> (yaw deg, positive left; lever arm x, y in the ego frame, metres). The lever arms
# are the rounded nuScenes ones (there measured from the rear axle; here from the ego origin).
_LAYOUT = (
    ("CAM_FRONT", 0.0, 1.70, 0.00),
    ("CAM_FRONT_RIGHT", -55.0, 1.55, -0.49),
    ("CAM_FRONT_LEFT", 55.0, 1.52, 0.49),
    ("CAM_BACK", 180.0, 0.03, 0.00),
    ("CAM_BACK_LEFT", 110.0, 1.04, 0.48),
    ("CAM_BACK_RIGHT", -110.0, 1.02, -0.48),
)


#: Argoverse 2 ring cameras, in the order of subset_A's ``sensor`` block: (name, width, height,
#: fx at that size, yaw deg (positive left), pitch deg (positive down), lever arm x, y, z in
#: metres). Rounded from the calibration of the Argoverse 2 sensor log
#: 7fab2350-7eaf-3b7e-a39d-6937a4c1bede as av2-api ships it (tests/unit/test_data/sensor/val/
#: .../calibration/{intrinsics,egovehicle_SE3_sensor}.feather); there the lever arms are measured
#: from the rear axle, here from the ego origin. The principal point is moved to the image centre
#: (published: within 12 px of it) and the radial distortion (k1 ~ -0.28) is left out: the renderer
#: is a pinhole.
AV2_LAYOUT = (
    ("ring_front_center", 1550, 2048, 1776.0, 0.0, 0.0, 1.64, 0.00, 1.40),
    ("ring_front_left", 2048, 1550, 1687.5, 45.0, 2.8, 1.55, 0.20, 1.39),
    ("ring_front_right", 2048, 1550, 1685.9, -45.0, 3.0, 1.55, -0.20, 1.40),
    ("ring_rear_left", 2048, 1550, 1683.9, 153.1, 0.1, 1.09, 0.13, 1.42),
    ("ring_rear_right", 2048, 1550, 1689.2, -152.8, 0.0, 1.10, -0.13, 1.42),
    ("ring_side_left", 2048, 1550, 1688.2, 99.2, 2.8, 1.31, 0.28, 1.41),
    ("ring_side_right", 2048, 1550, 1686.8, -98.9, 3.0, 1.31, -0.28, 1.40),
)
#: Argoverse 2's landscape ring-camera size; ``Rig.argoverse2(scale)`` scales every camera by ``scale``
AV2_REFERENCE_SIZE = (2048, 1550)
#: rig name (``[rig] cameras``) -> the OpenLane-V2 subset whose layout it is
RIG_SUBSETS = {"nuscenes": "subset_B", "av2": "subset_A"}


def ego_R_cam_from_yaw(yaw: float, pitch: float = 0.0) -> np.ndarray:
    """Rotation of an OpenCV camera looking along ego yaw ``yaw`` (radians, positive left),
    tilted ``pitch`` radians down (0: level), with no roll.

    Columns are the camera axes in the ego frame: x (right), y (down), z (optical axis).

    Shape:
        - output: :math:`(3, 3)`
    """
    c, s = math.cos(yaw), math.sin(yaw)
    forward = np.array([c, s, 0.0])
    right = np.array([s, -c, 0.0])
    down = np.array([0.0, 0.0, -1.0])
    if pitch != 0.0:  # tilt the optical axis down about the camera's x axis
        cp, sp = math.cos(pitch), math.sin(pitch)
        forward, down = cp * forward + sp * down, cp * down - sp * forward
    return np.stack([right, down, forward], axis=1)


def intrinsics_from_hfov(hfov_deg: float, width: int, height: int) -> np.ndarray:
    """Pinhole K with square pixels at the reference size, scaled to ``width`` x ``height``.

    ``fx = (W_ref / 2) / tan(hfov / 2) * W / W_ref``, ``fy = fx_ref * H / H_ref``,
    principal point at the image centre.

    Args:
        hfov_deg: horizontal field of view at the reference size, degrees.
        width: image width, pixels.
        height: image height, pixels.

    Returns:
        the camera matrix.

    Shape:
        - output: :math:`(3, 3)`
    """
    ref_w, ref_h = REFERENCE_SIZE
    f_ref = 0.5 * ref_w / math.tan(math.radians(hfov_deg) / 2)
    return np.array([[f_ref * width / ref_w, 0.0, width / 2],
                     [0.0, f_ref * height / ref_h, height / 2],
                     [0.0, 0.0, 1.0]])


def _rot_xyz(ang: np.ndarray) -> np.ndarray:
    """R = Rz(c) @ Ry(b) @ Rx(a) for ``ang = (a, b, c)`` radians."""
    a, b, c = ang
    rx = np.array([[1, 0, 0], [0, math.cos(a), -math.sin(a)], [0, math.sin(a), math.cos(a)]])
    ry = np.array([[math.cos(b), 0, math.sin(b)], [0, 1, 0], [-math.sin(b), 0, math.cos(b)]])
    rz = np.array([[math.cos(c), -math.sin(c), 0], [math.sin(c), math.cos(c), 0], [0, 0, 1]])
    return rz @ ry @ rx


@dataclass(frozen=True)
class Camera:
    """One pinhole camera, no distortion.

    Attributes:
        name: nuScenes channel name.
        K: (3, 3) intrinsics.
        ego_SE3_cam: (4, 4) camera -> ego (the OpenLane-V2 extrinsic).
        width: image width, pixels.
        height: image height, pixels.
    """

    name: str
    K: np.ndarray
    ego_SE3_cam: np.ndarray
    width: int
    height: int

    @property
    def cam_SE3_ego(self) -> np.ndarray:
        """(4, 4) ego -> camera."""
        return inverse_se3(self.ego_SE3_cam)

    @property
    def position_ego(self) -> np.ndarray:
        """(3,) camera centre in the ego frame."""
        return self.ego_SE3_cam[:3, 3].copy()

    def project(self, points_ego: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Project ego-frame points into the image.

        Points behind the camera get a negative depth; their ``uv`` is still computed
        (and meaningless): filter on ``depth > 0``.

        Args:
            points_ego: points in the ego frame.

        Returns:
            ``uv`` pixel coordinates and ``depth`` (camera z, metres).

        Shape:
            - points_ego: :math:`(N, 3)`
            - uv: :math:`(N, 2)`
            - depth: :math:`(N,)`
        """
        points_ego = np.asarray(points_ego, dtype=np.float64)
        if points_ego.ndim != 2 or points_ego.shape[1] != 3:
            raise ValueError(f"Camera.project: expected points_ego (N, 3), got {points_ego.shape}")
        points_cam = transform_points(self.cam_SE3_ego, points_ego)
        depth = points_cam[:, 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            uvw = points_cam @ self.K.T
            uv = uvw[:, :2] / uvw[:, 2:3]
        return uv, depth

    def unproject(self, uv: np.ndarray, depth: np.ndarray) -> np.ndarray:
        """Lift pixels with known camera depth back to the ego frame.

        Args:
            uv: pixel coordinates.
            depth: camera z, metres.

        Returns:
            points in the ego frame.

        Shape:
            - uv: :math:`(N, 2)`
            - depth: :math:`(N,)`
            - output: :math:`(N, 3)`
        """
        uv = np.asarray(uv, dtype=np.float64)
        depth = np.asarray(depth, dtype=np.float64)
        if uv.ndim != 2 or uv.shape[1] != 2 or depth.shape != (len(uv),):
            raise ValueError(f"Camera.unproject: expected uv (N, 2) and depth (N,), got "
                             f"{uv.shape} and {depth.shape}")
        rays = np.column_stack([uv, np.ones(len(uv))]) @ np.linalg.inv(self.K).T
        return transform_points(self.ego_SE3_cam, rays * depth[:, None])

    def sensor_entry(self, image_path: str) -> dict:
        """This camera's entry of the OpenLane-V2 ``sensor`` block (numpy arrays)."""
        return {
            "image_path": image_path,
            "extrinsic": {"rotation": self.ego_SE3_cam[:3, :3].copy(),
                          "translation": self.ego_SE3_cam[:3, 3].copy()},
            "intrinsic": {"K": self.K.copy(), "distortion": np.zeros(5)},
        }


@dataclass(frozen=True)
class Rig:
    """An ordered set of cameras; ``cameras[0]`` is the front camera (CAM_FRONT, ring_front_center)."""

    cameras: tuple[Camera, ...]

    @classmethod
    def nuscenes(cls, width: int = 1600, height: int = 900) -> Rig:
        """The six subset_B cameras, in OpenLane-V2 order, level, at 1.55 m.

        Args:
            width: image width, pixels (K scales with it).
            height: image height, pixels.
        """
        cameras = []
        for name, yaw_deg, x, y in _LAYOUT:
            hfov = HFOV_DEG.get(name, HFOV_DEG["standard"])
            rotation = ego_R_cam_from_yaw(math.radians(yaw_deg))
            cameras.append(Camera(name=name, K=intrinsics_from_hfov(hfov, width, height),
                                  ego_SE3_cam=se3(rotation, np.array([x, y, CAMERA_HEIGHT])),
                                  width=width, height=height))
        return cls(tuple(cameras))

    @classmethod
    def argoverse2(cls, scale: float = 1.0) -> Rig:
        """The seven subset_A ring cameras (`AV2_LAYOUT`), ``ring_front_center`` first and portrait.

        Args:
            scale: image size factor on the Argoverse 2 sizes (2048 x 1550, the front camera
                1550 x 2048); K scales with it (:meth:`scaled`).
        """
        cameras = []
        for name, width, height, fx, yaw_deg, pitch_deg, x, y, z in AV2_LAYOUT:
            K = np.array([[fx, 0.0, width / 2], [0.0, fx, height / 2], [0.0, 0.0, 1.0]])
            rotation = ego_R_cam_from_yaw(math.radians(yaw_deg), math.radians(pitch_deg))
            cameras.append(Camera(name=name, K=K, ego_SE3_cam=se3(rotation, np.array([x, y, z])),
                                  width=width, height=height))
        return cls(tuple(cameras)).scaled(scale)

    @classmethod
    def named(cls, cameras: str, image_size: tuple[int, int] = REFERENCE_SIZE) -> Rig:
        """The rig ``cameras`` (``"nuscenes"`` or ``"av2"``) for a preset's ``[rig] image_size``.

        ``image_size`` is the nuScenes camera size; the Argoverse 2 rig is scaled by the same
        factor, ``image_size[0] / 1600`` (640 x 360 -> 819 x 620 and the portrait 620 x 819).
        """
        if cameras == "nuscenes":
            return cls.nuscenes(*image_size)
        if cameras == "av2":
            return cls.argoverse2(image_size[0] / REFERENCE_SIZE[0])
        raise ValueError(f"Rig.named: expected one of {sorted(RIG_SUBSETS)}, got {cameras!r}")

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(c.name for c in self.cameras)

    @property
    def front(self) -> Camera:
        """The front camera (``cameras[0]``: CAM_FRONT or ring_front_center), the one traffic
        elements are annotated in."""
        return self.cameras[0]

    def camera(self, name: str) -> Camera:
        for cam in self.cameras:
            if cam.name == name:
                return cam
        raise KeyError(f"no camera {name!r} in rig {self.names}")

    def jittered(self, rng: np.random.Generator, *, rotation_deg: float = 0.0, translation_m: float = 0.0,
                 focal_frac: float = 0.0) -> Rig:
        """This rig with seeded calibration noise; the result is the truth to render and to write.

        Per camera: the pose is perturbed by a rotation of independent normal angles (std
        ``rotation_deg``) about the camera's own x, y, z axes, applied on the camera side
        (``ego_SE3_cam @ R``), and a normal translation (std ``translation_m`` per ego axis). The
        focal length (``fx = fy``) is scaled by ``1 + N(0, focal_frac)`` (clipped to +-3 sigma);
        the principal point stays at the image centre and pixels stay square (what the renderer
        can reproduce). Zero stds draw nothing and return ``self``. Draw it once per segment.

        Args:
            rng: the segment's generator.
            rotation_deg: pose-angle std, degrees.
            translation_m: lever-arm std, metres.
            focal_frac: relative focal-length std.
        """
        if rotation_deg == 0.0 and translation_m == 0.0 and focal_frac == 0.0:
            return self
        cams = []
        for cam in self.cameras:
            ang = np.radians(rng.normal(0.0, rotation_deg, 3)) if rotation_deg > 0 else np.zeros(3)
            dt = rng.normal(0.0, translation_m, 3) if translation_m > 0 else np.zeros(3)
            f = 1.0 + float(np.clip(rng.normal(0.0, focal_frac), -3 * focal_frac, 3 * focal_frac)) \
                if focal_frac > 0 else 1.0
            T = cam.ego_SE3_cam.copy()
            T[:3, :3] = T[:3, :3] @ _rot_xyz(ang)
            T[:3, 3] = T[:3, 3] + dt
            K = cam.K.copy()
            K[0, 0] *= f
            K[1, 1] *= f
            cams.append(Camera(cam.name, K, T, cam.width, cam.height))
        return Rig(tuple(cams))

    def miscalibrated(self, rng: np.random.Generator, *, yaw_deg: float = 0.0, pitch_deg: float = 0.0,
                      lever_arm_m: float = 0.0) -> Rig:
        """This rig as a wrong calibration would describe it (what is written, not what is rendered).

        Per camera: the pose is turned by exactly ``+-yaw_deg`` about the camera's vertical (y) axis
        and ``+-pitch_deg`` about its horizontal (x) axis, applied on the camera side
        (``ego_SE3_cam @ R``), the signs seeded; the lever arm moves ``lever_arm_m`` metres in a
        seeded horizontal direction of the ego frame. The draws do not depend on the magnitudes, so
        one seed gives the same signs and directions at every magnitude. All zero returns ``self``.

        Args:
            rng: the segment's generator (its own stream).
            yaw_deg / pitch_deg: angle errors, degrees.
            lever_arm_m: translation error, metres.
        """
        if yaw_deg == 0.0 and pitch_deg == 0.0 and lever_arm_m == 0.0:
            return self
        cams = []
        for cam in self.cameras:
            signs = rng.choice([-1.0, 1.0], size=2)
            heading = rng.uniform(0.0, 2 * math.pi)
            T = cam.ego_SE3_cam.copy()
            T[:3, :3] = T[:3, :3] @ _rot_xyz(np.radians([signs[1] * pitch_deg, signs[0] * yaw_deg, 0.0]))
            T[:3, 3] = T[:3, 3] + lever_arm_m * np.array([math.cos(heading), math.sin(heading), 0.0])
            cams.append(Camera(cam.name, cam.K.copy(), T, cam.width, cam.height))
        return Rig(tuple(cams))

    def scaled(self, scale: float) -> Rig:
        """The rig at ``round(W * scale) x round(H * scale)``: K scaled by ``W' / W`` on both axes
        (pixels stay square), principal point at the new image centre. ``scale == 1`` returns ``self``."""
        if scale == 1.0:
            return self
        cams = []
        for cam in self.cameras:
            w, h = max(1, round(cam.width * scale)), max(1, round(cam.height * scale))
            s = w / cam.width
            K = np.array([[cam.K[0, 0] * s, 0.0, w / 2], [0.0, cam.K[1, 1] * s, h / 2], [0.0, 0.0, 1.0]])
            cams.append(Camera(cam.name, K, cam.ego_SE3_cam.copy(), w, h))
        return Rig(tuple(cams))

    def sensor_block(self, image_path_fn: Callable[[str], str]) -> dict:
        """The OpenLane-V2 ``sensor`` block.

        Args:
            image_path_fn: camera name -> relative image path (e.g.
                ``lambda cam: f"{split}/{seg}/image/{cam}/{ts}.jpg"``).

        Returns:
            ``{CAM: {image_path, extrinsic {rotation, translation}, intrinsic {K, distortion}}}``
            with numpy arrays, in rig order.
        """
        return {cam.name: cam.sensor_entry(image_path_fn(cam.name)) for cam in self.cameras}


def subset_rig_name(subset: str, preset_rig: str) -> str:
    """The rig a run renders: the subset's own (``subset_A``: ``"av2"``, ``subset_B``: ``"nuscenes"``),
    or ``preset_rig`` (the preset's ``[rig] cameras``) for any other subset name."""
    for name, rig_subset in RIG_SUBSETS.items():
        if rig_subset == subset:
            return name
    return preset_rig

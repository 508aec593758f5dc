"""Mitsuba 3 renderer of the six-camera rig: RGB (path tracer), exact semantic ids and z-depth.

Camera model (proved by ``tests/simdata/render``):
    * One ``batch`` sensor holds a ``perspective`` sub-sensor per rig camera, in rig order; the
      film is ``n * W`` wide and camera ``i`` is columns ``[i W, (i+1) W)``. Box reconstruction
      filter, so no sample leaks across a seam. A rig with cameras of several sizes (subset_A's
      portrait ``ring_front_center``) gets one batch sensor per size (``_size_groups``), the first
      size's named ``sensor``, the others ``sensor_1``, ...; a one-size rig is exactly one batch.
    * ``fov`` is the horizontal one from ``fx`` (``fov_axis='x'``), pixels are square
      (``fx == fy`` is required), the principal point is the image centre (required), so
      ``principal_point_offset`` is zero.
    * Mitsuba <-> OpenCV camera frames: :func:`mitsuba_to_world` (the one place it is written).
    * Film pixel ``(col, row)`` spans ``[col, col+1) x [row, row+1)``; its centre is
      ``(col + 0.5, row + 0.5)``, the rig's convention.
Segmentation and depth: one ray per pixel centre from the same batch sensor
(``sensor.sample_ray`` at film position ``((i W + col + 0.5) / (n W), (row + 0.5) / H)``),
``scene.ray_intersect``, then a registry-id -> class table built from ``scene.shapes_dr()``.
Depth is the hit point's camera z (along the optical axis), metres; 0 where nothing is hit.
Coverage-aware labels (``LabelSampling`` with ``samples = k > 1``, off by default): the semantic
pass also casts ``k x k`` rays per pixel at the sub-pixel centres ``((a + 0.5) / k, (b + 0.5) / k)``;
a pixel whose centre ray hits none of the ``thin`` classes takes the thin class that covers the
largest fraction of its sub-samples, when that fraction is at least ``coverage`` (ties: the first
in ``thin``). A pixel-centre hit of a thin class is kept, so every thin class only gains pixels;
depth and RGB are the pixel-centre / path-traced ones either way.

Per frame only the camera poses, the vehicle boxes and the lit lamps change; they are written
through ``mi.traverse`` + ``params.update()`` (no scene reload, the compiled kernels are reused).
The RGB sample seed is a CRC32 of the frame timestamp.
"""

from __future__ import annotations

import math
import os
import tempfile
import zlib
from dataclasses import dataclass

import numpy as np

from simdata.records import EgoFrame
from simdata.render import llvm, materials, post
from simdata.render.post import linear_to_srgb8
from simdata.render.world import World
from simdata.rig import Camera, Rig
from simdata.semantics import SemanticClass

#: Mitsuba camera axes (x left, y up, z forward) from OpenCV ones (x right, y down, z forward).
CV_TO_MITSUBA = np.diag([-1.0, -1.0, 1.0, 1.0])
NEAR_CLIP = 0.05
FAR_CLIP = 5000.0
LAMP_SAMPLING_WEIGHT = 0.0  # lamps are seen, not sampled as light sources


def mitsuba(variant: str | None = None):
    """``(mi, dr)`` with ``variant`` set (None: the one :func:`simdata.render.llvm.select_variant` picks)."""
    variant = variant or llvm.select_variant()
    import drjit as dr
    import mitsuba as mi

    if mi.variant() != variant:
        mi.set_variant(variant)
    return mi, dr


@dataclass
class CameraImages:
    """One camera's outputs.

    Attributes:
        rgb: (H, W, 3) uint8 sRGB.
        semantic: (H, W) uint8 ``SemanticClass`` ids.
        depth: (H, W) float32 camera z, metres; 0 = no hit (sky).
        jpeg_quality: quality of the written JPEG (the look's camera effect; 90 by default).
    """

    rgb: np.ndarray
    semantic: np.ndarray
    depth: np.ndarray
    jpeg_quality: int = 90


def mitsuba_to_world(world_SE3_cam: np.ndarray) -> np.ndarray:
    """THE Mitsuba <-> OpenCV camera-frame conversion (the only place it is written down).

    The rig's camera frame is OpenCV's: x right, y down, z forward (optical axis); its pose is
    ``world_SE3_cam = world_SE3_ego @ ego_SE3_cam`` with ``ego_SE3_cam`` the written extrinsic.
    Mitsuba's ``perspective`` sensor looks along its local +z with +x to the *left* and +y *up*
    (so that image column grows to the right, row downwards). The two frames share z and differ
    by a half turn about it, so Mitsuba's ``to_world`` is

        ``to_world = world_SE3_cam @ diag(-1, -1, 1, 1)``  (``CV_TO_MITSUBA``, its own inverse).

    Args:
        world_SE3_cam: (4, 4) OpenCV camera -> world.

    Returns:
        (4, 4) Mitsuba sensor ``to_world``.
    """
    return np.asarray(world_SE3_cam, dtype=np.float64) @ CV_TO_MITSUBA


def _check_camera(cam: Camera) -> float:
    """Horizontal FOV (degrees) of a camera Mitsuba's pinhole can reproduce exactly."""
    K = cam.K
    if abs(K[0, 0] - K[1, 1]) > 1e-6 * K[0, 0] or abs(K[0, 1]) > 1e-9:
        raise ValueError(f"{cam.name}: the renderer needs square pixels and no skew, got K={K.tolist()}")
    if abs(K[0, 2] - cam.width / 2) > 1e-6 or abs(K[1, 2] - cam.height / 2) > 1e-6:
        raise ValueError(f"{cam.name}: the principal point must be the image centre "
                         f"({cam.width / 2}, {cam.height / 2}), got ({K[0, 2]}, {K[1, 2]})")
    return math.degrees(2.0 * math.atan(0.5 * cam.width / K[0, 0]))


def _size_groups(cameras) -> list[tuple[tuple[int, int], list[int]]]:
    """``[((W, H), [camera indices]), ...]``: the rig's cameras by image size, sizes in the order
    their first camera appears, indices in rig order (one batch sensor renders each group)."""
    groups: dict[tuple[int, int], list[int]] = {}
    for i, cam in enumerate(cameras):
        groups.setdefault((cam.width, cam.height), []).append(i)
    return list(groups.items())


@dataclass(frozen=True)
class LabelSampling:
    """How the semantic pass samples a pixel (see the module docstring).

    Attributes:
        samples: ``k``: ``k x k`` sub-pixel rays per pixel; 1 = the pixel-centre ray alone (exact
            labels, the default).
        coverage: the fraction of a pixel's sub-samples a thin class needs to win the pixel, in (0, 1].
        thin: ``SemanticClass`` ids of the thin classes, in tie-break order.
    """

    samples: int = 1
    coverage: float = 0.25
    thin: tuple[int, ...] = ()

    def __post_init__(self):
        if self.samples < 1 or not 0.0 < self.coverage <= 1.0:
            raise ValueError(f"label sampling needs samples >= 1 and coverage in (0, 1], got {self.samples}, "
                             f"{self.coverage}")

    @property
    def exact(self) -> bool:
        """True when the labels are the pixel-centre samples alone."""
        return self.samples == 1 or not self.thin


def frame_seed(timestamp: int) -> int:
    """The RGB sampler seed of a frame (CRC32 of its timestamp)."""
    return zlib.crc32(str(int(timestamp)).encode())


class Renderer:
    """Renders a ``World`` through a ``Rig``.

    Args:
        world: the segment's meshes.
        rig: camera rig (at full size; ``resolution_scale`` shrinks it, see :meth:`Rig.scaled`).
        spp: samples per pixel (RGB).
        max_depth: path-tracer depth.
        resolution_scale: image size factor.
        threads: ``dr.set_thread_count`` (llvm only); None leaves drjit's default.
        layout: ``"batch"`` (one batch sensor, default) or ``"separate"`` (one sensor per camera,
            rendered one after the other; for the benchmark).
        variant: a Mitsuba variant to use (``cuda_ad_rgb`` on a GPU); None: ``llvm_ad_rgb`` when a
            working libLLVM is found, else ``scalar_rgb``.
        labels: how the semantic pass samples a pixel (``LabelSampling``; None: pixel centres).
    """

    def __init__(self, world: World, rig: Rig, *, spp: int = 16, max_depth: int = 3,
                 resolution_scale: float = 1.0, threads: int | None = None, layout: str = "batch",
                 variant: str | None = None, labels: LabelSampling | None = None):
        if layout not in ("batch", "separate"):
            raise ValueError(f"layout must be 'batch' or 'separate', got {layout!r}")
        self.mi, self.dr = mitsuba(variant)
        mi, dr = self.mi, self.dr
        self.variant = mi.variant()
        if threads is not None and self.variant.startswith("llvm"):
            dr.set_thread_count(int(threads))
        self.world, self.spp, self.max_depth, self.layout = world, int(spp), int(max_depth), layout
        self.rig = rig.scaled(resolution_scale)
        self._groups = _size_groups(self.rig.cameras)
        (self.width, self.height) = self._groups[0][0]  # the front camera's size
        self._fovs = [_check_camera(c) for c in self.rig.cameras]
        self.scene = self._load(np.eye(4))
        self.params = mi.traverse(self.scene)
        self._dynamic = [p.name for p in world.parts if p.dynamic]
        self._class_lut = self._class_table()
        self._pixel_samples = self._pixel_centres()
        self.labels = labels or LabelSampling()

    # ------------------------------------------------------------------ scene
    def _to_world(self, world_SE3_ego: np.ndarray, cam: Camera):
        return self.mi.ScalarTransform4f(mitsuba_to_world(world_SE3_ego @ cam.ego_SE3_cam))

    def _sensor(self, cam: Camera, fov: float, world_SE3_ego: np.ndarray, film: dict | None) -> dict:
        d = {"type": "perspective", "fov": fov, "fov_axis": "x", "near_clip": NEAR_CLIP,
             "far_clip": FAR_CLIP, "to_world": self._to_world(world_SE3_ego, cam)}
        if film is not None:
            d["film"] = film
            d["sampler"] = {"type": "independent", "sample_count": self.spp}
        return d

    def _film(self, width: int, height: int) -> dict:
        return {"type": "hdrfilm", "width": width, "height": height, "rfilter": {"type": "box"},
                "pixel_format": "rgb", "component_format": "float32"}

    def _load(self, world_SE3_ego: np.ndarray):
        mi = self.mi
        look = self.world.appearance
        scene = {"type": "scene", "integrator": {"type": "path", "max_depth": self.max_depth},
                 **materials.emitters(look)}  # sky + sun (no sun under the varied look's overcast)
        if self.layout == "batch":
            for g, ((w, h), members) in enumerate(self._groups):
                batch = {"type": "batch", "film": self._film(len(members) * w, h),
                         "sampler": {"type": "independent", "sample_count": self.spp}}
                for i in members:
                    batch[self.rig.cameras[i].name] = self._sensor(self.rig.cameras[i], self._fovs[i], world_SE3_ego, None)
                scene[self._batch_key(g)] = batch
        else:
            for k, (cam, fov) in enumerate(zip(self.rig.cameras, self._fovs)):
                scene[f"sensor_{k}_{cam.name}"] = self._sensor(cam, fov, world_SE3_ego,
                                                               self._film(cam.width, cam.height))
        with tempfile.TemporaryDirectory(prefix="hgeo-render-") as tmp:
            for part in self.world.parts:
                path = os.path.join(tmp, part.name + ".ply")
                shape = materials.shape(mi, part, path)  # PLY (+ uv) and BSDF (texture, wet gloss)
                if part.emission is not None:
                    shape["emitter"] = {"type": "area", "sampling_weight": LAMP_SAMPLING_WEIGHT,
                                        "radiance": {"type": "rgb", "value": list(part.emission)}}
                scene[part.name] = shape
            return mi.load_dict(scene, optimize=False)  # no mesh merging: one shape per class part

    def _class_table(self) -> np.ndarray:
        """registry id -> SemanticClass (0 for anything unknown)."""
        by_name = {p.name: int(p.semantic) for p in self.world.parts}
        shapes = self.scene.shapes()
        if self.variant.startswith("scalar"):
            return np.zeros(1, dtype=np.uint8)  # scalar mode looks shapes up by id()
        ids = np.asarray(self.dr.reinterpret_array(self.mi.UInt32, self.scene.shapes_dr()), dtype=np.int64)
        lut = np.zeros(int(ids.max()) + 1, dtype=np.uint8)
        for rid, shape in zip(ids, shapes):
            lut[rid] = by_name[shape.id()]
        return lut

    @staticmethod
    def _batch_key(group: int) -> str:
        return "sensor" if group == 0 else f"sensor_{group}"

    def _sensor_cameras(self) -> list[list[int]]:
        """Camera indices of each scene sensor, in ``scene.sensors()`` order."""
        if self.layout == "batch":
            return [members for _, members in self._groups]
        return [[k] for k in range(len(self.rig.cameras))]

    def _pixel_centres(self, offset: tuple[float, float] = (0.5, 0.5)):
        """Per scene sensor: film positions ``(u, v)`` of the point ``offset`` (in pixels from its
        top-left corner; default the centre) of every pixel of its cameras, camera-major, row-major."""
        out = []
        for members in self._sensor_cameras():
            n, w, h = len(members), self.rig.cameras[members[0]].width, self.rig.cameras[members[0]].height
            cols, rows = np.meshgrid(np.arange(w, dtype=np.float64), np.arange(h, dtype=np.float64))
            u = np.concatenate([(i * w + cols.ravel() + offset[0]) / (n * w) for i in range(n)])
            v = np.tile((rows.ravel() + offset[1]) / h, n)
            out.append((u.astype(np.float32), v.astype(np.float32)))
        return out

    # ------------------------------------------------------------------ per frame
    def update(self, ego: EgoFrame) -> None:
        """Move the cameras to the ego pose, place the vehicles, light the lamps."""
        mi, p = self.mi, self.params
        for g, members in enumerate(self._sensor_cameras()):
            for k in members:
                cam = self.rig.cameras[k]
                key = (f"{self._batch_key(g)}.{cam.name}.to_world" if self.layout == "batch"
                       else f"sensor_{k}_{cam.name}.to_world")
                p[key] = self._to_world(ego.world_SE3_ego, cam)
        for name, verts in self.world.frame_vertices(ego).items():
            if name in self._dynamic:
                p[f"{name}.vertex_positions"] = mi.Float(np.ascontiguousarray(verts, dtype=np.float32).ravel())
        p.update()

    def render_rgb(self, seed: int):
        """(n, H, W, 3) linear RGB float32 of the current state; a list of (H_i, W_i, 3), one per
        camera in rig order, when the cameras differ in size."""
        mi = self.mi
        images: list[np.ndarray | None] = [None] * len(self.rig.cameras)
        for s, members in enumerate(self._sensor_cameras()):
            img = np.asarray(mi.render(self.scene, sensor=s, seed=seed, spp=self.spp), dtype=np.float32)
            w = self.rig.cameras[members[0]].width
            for j, k in enumerate(members):
                images[k] = img[:, j * w:(j + 1) * w, :3]
        return np.stack(images) if len(self._groups) == 1 else images

    def _hits(self, s: int, u: np.ndarray, v: np.ndarray, points: bool = True):
        """``(valid (N,) bool, hit points (N, 3), class ids (N,))`` of the rays of scene sensor ``s``
        at film positions ``(u, v)`` (the scene as currently updated); the points are None when
        not ``points``."""
        mi, dr = self.mi, self.dr
        if self.variant.startswith("scalar"):
            by_name = {p.name: int(p.semantic) for p in self.world.parts}
            sensor = self.scene.sensors()[s]
            cls, hit, ok = np.zeros(len(u), dtype=np.uint8), np.zeros((len(u), 3)), np.zeros(len(u), dtype=bool)
            for j in range(len(u)):
                ray, _ = sensor.sample_ray(0.0, 0.5, mi.Point2f(float(u[j]), float(v[j])), mi.Point2f(0.5, 0.5))
                si = self.scene.ray_intersect(ray)
                if si.is_valid():
                    ok[j] = True
                    cls[j] = by_name.get(si.shape.id(), 0)
                    hit[j] = np.asarray(si.p)
            return ok, hit, cls
        ray, _ = self.scene.sensors()[s].sample_ray(0.0, 0.5, mi.Point2f(u, v), mi.Point2f(0.5, 0.5))
        si = self.scene.ray_intersect(ray)
        valid = np.asarray(si.is_valid(), dtype=bool)
        rid = np.asarray(dr.reinterpret_array(mi.UInt32, si.shape), dtype=np.int64)
        cls = np.where(valid, self._class_lut[np.clip(rid, 0, len(self._class_lut) - 1)], 0)
        if not points:
            return valid, None, cls
        p = np.asarray(si.p, dtype=np.float64)
        p = p.T if p.shape[0] == 3 and p.ndim == 2 and p.shape[1] != 3 else p
        return valid, p.reshape(-1, 3), cls

    def cast(self, ego: EgoFrame):
        """Pixel-centre rays of the current state: ``(semantic (n, H, W) uint8, depth (n, H, W) float32)``;
        lists of (H_i, W_i) arrays, one per camera in rig order, when the cameras differ in size.
        With coverage-aware ``labels`` the semantic ids are those of :meth:`_coverage_labels`."""
        per_sensor = []
        for s, members in enumerate(self._sensor_cameras()):
            valid, p, cls = self._hits(s, *self._pixel_samples[s])
            if not self.labels.exact:
                cls = self._coverage_labels(s, cls)
            per_sensor.append((members, valid, p, cls))
        return self._per_camera(ego, per_sensor)

    def _coverage_labels(self, s: int, centre: np.ndarray) -> np.ndarray:
        """(N,) class ids of scene sensor ``s``'s pixels: the pixel-centre ids ``centre``, where a
        thin class of ``labels`` covering at least ``labels.coverage`` of the ``k x k`` sub-samples
        wins a pixel whose centre ray hits no thin class."""
        k, thin = self.labels.samples, np.asarray(self.labels.thin, dtype=np.int64)
        counts = np.zeros((len(thin), len(centre)), dtype=np.int32)
        for a in range(k):
            for b in range(k):
                u, v = self._pixel_centres(((b + 0.5) / k, (a + 0.5) / k))[s]
                cls = self._hits(s, u, v, points=False)[2]
                counts += cls[None, :] == thin[:, None]
        best = counts.argmax(axis=0)  # first of the most-covering thin classes
        wins = counts[best, np.arange(len(centre))] >= self.labels.coverage * k * k - 1e-9
        out = np.asarray(centre).copy()
        take = wins & ~np.isin(out, thin)
        out[take] = thin[best[take]]
        return out

    def _per_camera(self, ego: EgoFrame, per_sensor):
        """Split each sensor's ray results ``(members, valid, hit points, class ids)`` into the
        cameras' semantic and depth images (stacked when the cameras share one size)."""
        semantic: list[np.ndarray | None] = [None] * len(self.rig.cameras)
        depth: list[np.ndarray | None] = [None] * len(self.rig.cameras)
        for members, valid, p, cls in per_sensor:
            w, h = self.rig.cameras[members[0]].width, self.rig.cameras[members[0]].height
            valid, p = valid.reshape(len(members), h * w), p.reshape(len(members), h * w, 3)
            cls = cls.reshape(len(members), h, w).astype(np.uint8)
            for j, i in enumerate(members):
                world_SE3_cam = ego.world_SE3_ego @ self.rig.cameras[i].ego_SE3_cam
                z = np.zeros(h * w, dtype=np.float32)
                z[:] = np.where(valid[j], (p[j] - world_SE3_cam[:3, 3]) @ world_SE3_cam[:3, 2], 0.0)
                semantic[i], depth[i] = cls[j], z.reshape(h, w)
        if len(self._groups) == 1:
            return np.stack(semantic), np.stack(depth)
        return semantic, depth

    def _intersect(self, origins: np.ndarray, dirs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(valid (N,) bool, hit points (N, 3))`` of world rays (the scene as currently updated)."""
        mi = self.mi
        if self.variant.startswith("scalar"):
            ok, pts = np.zeros(len(origins), bool), np.zeros((len(origins), 3))
            for k, (o, d) in enumerate(zip(origins, dirs)):
                si = self.scene.ray_intersect(mi.Ray3f(mi.Point3f(*o), mi.Vector3f(*d)))
                if si.is_valid():
                    ok[k], pts[k] = True, np.asarray(si.p)
            return ok, pts
        o, d = np.ascontiguousarray(origins, np.float32), np.ascontiguousarray(dirs, np.float32)
        ray = mi.Ray3f(mi.Point3f(o[:, 0], o[:, 1], o[:, 2]), mi.Vector3f(d[:, 0], d[:, 1], d[:, 2]))
        si = self.scene.ray_intersect(ray)
        p = np.asarray(si.p, dtype=np.float64)
        p = p.T if p.ndim == 2 and p.shape[0] == 3 and p.shape[1] != 3 else p
        return np.asarray(si.is_valid(), dtype=bool), p.reshape(-1, 3)

    def te_visibility(self, ego: EgoFrame, elements, cam_name: str = "CAM_FRONT",
                      tolerance: float = 0.05) -> dict[str, float]:
        """Visible fraction of each traffic element's panel in one camera, from pixel-centre rays.

        For every element whose panel projects into the image: the pixels whose centre ray meets
        the panel rectangle (``te.center``, ``te.width`` x ``te.height``, facing ``te.normal``)
        are the panel's pixels; a pixel is *visible* when the scene's first hit along that ray
        lies on the element itself (within ``tolerance`` m of the panel plane's front, behind it
        by at most the housing depth, and inside the rectangle + ``tolerance``). Returns
        ``{te.id: visible / panel pixels}``; elements covering no pixel centre are left out.
        Moves the scene to ``ego`` (like :meth:`update`).
        """
        from simdata.render.world import HOUSING_DEPTH

        self.update(ego)
        cam = self.rig.camera(cam_name)
        world_SE3_cam = ego.world_SE3_ego @ cam.ego_SE3_cam
        R, c = world_SE3_cam[:3, :3], world_SE3_cam[:3, 3]
        Kinv = np.linalg.inv(cam.K)
        out, jobs = {}, []
        for te in elements:
            n = np.asarray(te.normal, float)
            up = np.array([0.0, 0.0, 1.0])
            right = np.cross(n, up)
            right /= np.linalg.norm(right)
            corners = np.array([te.center + sx * right * te.width / 2 + sz * up * te.height / 2
                                for sx in (-1, 1) for sz in (-1, 1)])
            pc = (corners - c) @ R  # camera frame
            if (pc[:, 2] <= 0.05).any() or (c - te.center) @ n <= 0:
                continue  # behind the camera, or seen from behind
            uv = (pc @ cam.K.T)[:, :2] / pc[:, 2:3]
            c0, r0 = np.maximum(np.floor(uv.min(axis=0)).astype(int), 0)
            c1, r1 = np.minimum(np.ceil(uv.max(axis=0)).astype(int), [cam.width - 1, cam.height - 1])
            if c1 < c0 or r1 < r0:
                continue
            cols, rows = np.meshgrid(np.arange(c0, c1 + 1) + 0.5, np.arange(r0, r1 + 1) + 0.5)
            d = np.column_stack([cols.ravel(), rows.ravel(), np.ones(cols.size)]) @ Kinv.T @ R.T
            s = ((te.center - c) @ n) / (d @ n)
            q = c + d * s[:, None] - te.center
            on = (s > 0) & (np.abs(q @ right) <= te.width / 2) & (np.abs(q[:, 2]) <= te.height / 2)
            if on.any():
                jobs.append((te, right, d[on] / np.linalg.norm(d[on], axis=1, keepdims=True)))
        if not jobs:
            return out
        dirs = np.concatenate([j[2] for j in jobs])
        ok, hit = self._intersect(np.broadcast_to(c, dirs.shape), dirs)
        k = 0
        for te, right, d in jobs:
            h, v = hit[k:k + len(d)] - te.center, ok[k:k + len(d)]
            k += len(d)
            along = h @ np.asarray(te.normal, float)
            mine = v & (along <= tolerance + 0.02) & (along >= -HOUSING_DEPTH - tolerance) \
                & (np.abs(h @ right) <= te.width / 2 + tolerance) & (np.abs(h[:, 2]) <= te.height / 2 + tolerance)
            out[te.id] = float(mine.mean())
        return out

    def render(self, ego: EgoFrame, *, rgb: bool = True) -> dict[str, CameraImages]:
        """All cameras of one frame, ``{CAM: CameraImages}`` in rig order (``rgb=False`` leaves RGB black)."""
        self.update(ego)
        if rgb:
            linear = self.render_rgb(frame_seed(ego.timestamp))
        else:
            linear = [np.zeros((c.height, c.width, 3), np.float32) for c in self.rig.cameras]
        semantic, depth = self.cast(ego)
        look, seed = self.world.appearance, frame_seed(ego.timestamp)
        # the plain look: sRGB alone; the varied one: haze + this camera's effects (simdata.render.post)
        srgb = [post.finish(linear[i], depth[i], look, cam.name, seed) for i, cam in enumerate(self.rig.cameras)]
        return {cam.name: CameraImages(rgb=srgb[i], semantic=semantic[i], depth=depth[i],
                                       jpeg_quality=look.camera(cam.name).jpeg_quality)
                for i, cam in enumerate(self.rig.cameras)}


__all__ = ["CV_TO_MITSUBA", "CameraImages", "LabelSampling", "Renderer", "SemanticClass", "frame_seed", "linear_to_srgb8",
           "mitsuba", "mitsuba_to_world"]

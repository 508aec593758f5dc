"""A visual check of calibration: ground truth drawn over a rendered camera image.

``overlay_png`` writes one PNG: left, the RGB with the frame's lane centerlines (projected with
the rig) and traffic-element boxes (``simdata.frame.project_traffic_element``); right, the
semantic map colourised with ``PALETTE`` and the same overlay.
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from simdata.frame import project_traffic_element
from simdata.geometry import inverse_se3, resample_polyline, transform_points
from simdata.records import EgoFrame, RoadMap, TECategory
from simdata.render.renderer import CameraImages
from simdata.render.world import SemanticClass
from simdata.rig import Camera

#: RGB colour per SemanticClass id
PALETTE = np.zeros((256, 3), dtype=np.uint8)
for _cls, _rgb in {
    SemanticClass.SKY: (70, 130, 180), SemanticClass.ROAD: (128, 64, 128), SemanticClass.LANE_MARKING: (255, 255, 255),
    SemanticClass.CROSSWALK: (255, 200, 0), SemanticClass.STOP_LINE: (255, 0, 0), SemanticClass.SIDEWALK: (244, 35, 232),
    SemanticClass.GROUND: (107, 142, 35), SemanticClass.VEHICLE: (0, 0, 142), SemanticClass.TRAFFIC_LIGHT: (250, 170, 30),
    SemanticClass.TRAFFIC_SIGN: (220, 220, 0), SemanticClass.POLE: (153, 153, 153),
}.items():
    PALETTE[int(_cls)] = _rgb


def colourise(semantic: np.ndarray) -> np.ndarray:
    """(H, W) class ids -> (H, W, 3) uint8 RGB."""
    return PALETTE[np.asarray(semantic, dtype=np.uint8)]


def draw_ground_truth(rgb: np.ndarray, roadmap: RoadMap, ego: EgoFrame, cam: Camera) -> np.ndarray:
    """A copy of ``rgb`` (H, W, 3 uint8) with centerlines (cyan) and TE boxes (red lights, yellow signs)."""
    out = np.ascontiguousarray(rgb.copy())
    ego_SE3_world = inverse_se3(ego.world_SE3_ego)
    scale = 4  # sub-pixel drawing
    for lane in roadmap.lanes:
        pts = resample_polyline(lane.centerline, 60)
        uv, z = cam.project(transform_points(ego_SE3_world, pts))
        ok = z > 0.5
        for a in range(len(pts) - 1):
            if ok[a] and ok[a + 1] and np.all(np.abs(uv[a:a + 2]) < 1e4):
                p0 = tuple(np.rint(uv[a] * scale).astype(int))
                p1 = tuple(np.rint(uv[a + 1] * scale).astype(int))
                cv2.line(out, p0, p1, (0, 255, 255), 1, cv2.LINE_AA, shift=2)
    for te in roadmap.traffic_elements:
        b = project_traffic_element(te, ego_SE3_world, cam)
        if b is None:
            continue
        colour = (255, 0, 0) if te.category == TECategory.TRAFFIC_LIGHT else (255, 255, 0)
        cv2.rectangle(out, tuple(np.rint(b[0] * scale).astype(int)), tuple(np.rint(b[1] * scale).astype(int)),
                      colour, 1, cv2.LINE_AA, shift=2)
    return out


def overlay_image(images: CameraImages, roadmap: RoadMap, ego: EgoFrame, cam: Camera) -> np.ndarray:
    """(H, 2W, 3) uint8 RGB: overlay on the render | overlay on the colourised semantic map."""
    return np.hstack([draw_ground_truth(images.rgb, roadmap, ego, cam),
                      draw_ground_truth(colourise(images.semantic), roadmap, ego, cam)])


def overlay_png(path, images: CameraImages, roadmap: RoadMap, ego: EgoFrame, cam: Camera) -> Path:
    """Write :func:`overlay_image` as a PNG (typically for CAM_FRONT) and return its path."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    cv2.imwrite(str(path), overlay_image(images, roadmap, ego, cam)[..., ::-1])
    return path

"""A visual check of calibration: ground truth drawn over a rendered camera image.

``overlay_png`` writes one PNG: left, the RGB with the frame's lane centerlines (the centerline
instances the info JSON is drawn from, ``simdata.roadmap.lane_layers``: merged chains, not SUMO's
pieces; projected with the rig) and traffic-element boxes (``simdata.frame.project_traffic_element``); right, the
semantic map colourised with ``PALETTE`` and the same overlay.
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from simdata.files import atomic_write
from simdata.frame import project_traffic_element
from simdata.geometry import inverse_se3, polyline_length, resample_polyline, transform_points
from simdata.records import EgoFrame, RoadMap, TECategory
from simdata.render.io import encode_image
from simdata.render.renderer import CameraImages
from simdata.rig import Camera
from simdata.roadmap import lane_layers
from simdata.semantics import SemanticClass

#: viewing colour per class (Cityscapes-like), ``{SemanticClass: (r, g, b)}``
PALETTE_RGB = {
    SemanticClass.SKY: (70, 130, 180), SemanticClass.ROAD: (128, 64, 128),
    SemanticClass.LANE_DIVIDER_DASHED: (255, 255, 255), SemanticClass.LANE_DIVIDER_SOLID: (255, 220, 0),
    SemanticClass.ROAD_BOUNDARY: (255, 0, 255), SemanticClass.PED_CROSSING: (0, 255, 255),
    SemanticClass.STOP_LINE: (255, 0, 0), SemanticClass.SIDEWALK: (244, 35, 232),
    SemanticClass.TERRAIN: (152, 251, 152), SemanticClass.VEHICLE: (0, 0, 142),
    SemanticClass.TRAFFIC_LIGHT: (250, 170, 30), SemanticClass.TRAFFIC_SIGN: (220, 220, 0),
    SemanticClass.BUILDING: (70, 70, 70), SemanticClass.VEGETATION: (107, 142, 35),
    SemanticClass.POLE: (153, 153, 153),
}
#: (256, 3) uint8 lookup table: class id -> RGB (unknown ids black)
PALETTE = np.zeros((256, 3), dtype=np.uint8)
for _cls, _rgb in PALETTE_RGB.items():
    PALETTE[int(_cls)] = _rgb


def semantic_palette() -> dict[str, list[int]]:
    """``{class name: [r, g, b]}`` for viewing ``semantic/`` images."""
    return {c.name.lower(): list(PALETTE_RGB[c]) for c in SemanticClass}


def palette_legend(row_h: int = 22, width: int = 260) -> np.ndarray:
    """(n * row_h, width, 3) uint8 RGB legend: a swatch and ``id name`` per class."""
    out = np.full((row_h * len(SemanticClass), width, 3), 255, np.uint8)
    for k, c in enumerate(SemanticClass):
        out[k * row_h + 2:(k + 1) * row_h - 2, 4:row_h + 10] = PALETTE_RGB[c]
        cv2.putText(out, f"{int(c):2d} {c.name.lower()}", (row_h + 18, (k + 1) * row_h - 6),
                    cv2.FONT_HERSHEY_SIMPLEX, 0.45, (0, 0, 0), 1, cv2.LINE_AA)
    return out


def write_palette(root) -> list[Path]:
    """Write ``root/palette.json`` (``{name: {"id", "rgb"}}``) and ``root/palette.png`` (legend), atomically."""
    import json

    from simdata.files import atomic_write
    from simdata.render.io import encode_image

    root = Path(root)
    data = {c.name.lower(): {"id": int(c), "rgb": list(PALETTE_RGB[c])} for c in SemanticClass}
    atomic_write(root / "palette.json", (json.dumps(data, indent=1) + "\n").encode())
    atomic_write(root / "palette.png", encode_image(".png", np.ascontiguousarray(palette_legend()[..., ::-1])))
    return [root / "palette.json", root / "palette.png"]


def colourise(semantic: np.ndarray) -> np.ndarray:
    """(H, W) class ids -> (H, W, 3) uint8 RGB."""
    return PALETTE[np.asarray(semantic, dtype=np.uint8)]


def draw_ground_truth(rgb: np.ndarray, roadmap: RoadMap, ego: EgoFrame, cam: Camera) -> np.ndarray:
    """A copy of ``rgb`` (H, W, 3 uint8) with centerlines (cyan) and TE boxes (red lights, yellow signs)."""
    out = np.ascontiguousarray(rgb.copy())
    ego_SE3_world = inverse_se3(ego.world_SE3_ego)
    scale = 4  # sub-pixel drawing
    for lane in lane_layers(roadmap)[0].lanes:
        pts = resample_polyline(lane.centerline, max(60, int(polyline_length(lane.centerline) / 2) + 1))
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
    atomic_write(path, encode_image(".png", np.ascontiguousarray(overlay_image(images, roadmap, ego, cam)[..., ::-1])))
    return path

"""The per-frame BEV road-structure raster: the exact target IPM is compared against.

``rasterize(ls_annotation)`` draws the ``annotation`` block of ``info/{ts}-ls.json`` (ego frame:
x forward, y left, metres) into a ``(C, H, W)`` uint8 grid, 255 = class present, one channel per
``CHANNELS`` entry:

====  ==============  =====================================================================
 ch   name            geometry (widths are the meshes' ones, ``simdata.render.world``)
====  ==============  =====================================================================
 0    divider         every ``lane_segment`` left / right laneline of type solid or dashed,
                      as a continuous line ``MARKING_WIDTH`` = 0.15 m wide (the annotation
                      carries no dash phase, so dash gaps are not drawn)
 1    boundary        ``area`` category 2 (road boundary) polylines, ``CURB_WIDTH`` = 0.3 m
 2    ped_crossing    ``area`` category 1 polygons, filled
 3    stop_line       ``stop_line`` segments, ``STOP_LINE_WIDTH`` = 0.4 m
====  ==============  =====================================================================

Lines are at least one pixel wide (``max(1, round(width / resolution))`` px, anti-aliasing off).

Grid convention: ``H = round((x_max - x_min) / resolution)``, ``W = round((y_max - y_min) /
resolution)``; **row 0 is the front** (x = ``x_max``), **column 0 is the left** (y = ``y_max``);
pixel ``(r, c)`` has its centre at ``x = x_max - (r + 0.5) res``, ``y = y_max - (c + 0.5) res``.
Defaults: 0.25 m/px over x in [-51.2, 51.2], y in [-25.6, 25.6] -> (4, 410, 205).

Files: ``bev/{ts}.png``, an RGBA PNG (8 bit): R = divider, G = boundary, B = ped_crossing,
A = stop_line (``write_bev`` / ``read_bev`` round-trip exactly).
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from simdata.render.io import _atomic_write, _encode
from simdata.render.world import CURB_WIDTH, MARKING_WIDTH, STOP_LINE_WIDTH, SemanticClass

CHANNELS = ("divider", "boundary", "ped_crossing", "stop_line")
LINE_WIDTHS = {"divider": MARKING_WIDTH, "boundary": CURB_WIDTH, "stop_line": STOP_LINE_WIDTH}
_SHIFT = 4  # cv2 fixed-point bits (sub-pixel vertex positions)


def grid_shape(resolution: float = 0.25, x_range=(-51.2, 51.2), y_range=(-25.6, 25.6)) -> tuple[int, int]:
    """(H, W) of the raster."""
    return (round((x_range[1] - x_range[0]) / resolution),
            round((y_range[1] - y_range[0]) / resolution))


def ego_to_pixel(points: np.ndarray, resolution: float = 0.25, x_range=(-51.2, 51.2),
                 y_range=(-25.6, 25.6)) -> np.ndarray:
    """(N, 2+) ego points -> (N, 2) continuous ``(col, row)``, integer values = pixel centres."""
    p = np.asarray(points, dtype=np.float64)
    return np.column_stack([(y_range[1] - p[:, 1]) / resolution - 0.5,
                            (x_range[1] - p[:, 0]) / resolution - 0.5])


def rasterize(lanesegment_annotation: dict, *, resolution: float = 0.25, x_range=(-51.2, 51.2),
              y_range=(-25.6, 25.6)) -> np.ndarray:
    """(4, H, W) uint8 raster of one frame's ``-ls.json`` ``annotation`` (see the module docstring)."""
    H, W = grid_shape(resolution, x_range, y_range)
    out = np.zeros((len(CHANNELS), H, W), dtype=np.uint8)
    scale = 1 << _SHIFT

    def fixed(points):
        return np.rint(ego_to_pixel(points, resolution, x_range, y_range) * scale).astype(np.int32)

    def lines(ch: int, polylines, width: float):
        px = max(1, round(width / resolution))
        pts = [fixed(p) for p in polylines if len(p) >= 2]
        if pts:
            img = np.ascontiguousarray(out[ch])
            cv2.polylines(img, pts, False, 255, px, cv2.LINE_8, shift=_SHIFT)
            out[ch] = img

    ann = lanesegment_annotation
    dividers = []
    for seg in ann.get("lane_segment", []):
        for side in ("left", "right"):
            if int(seg.get(f"{side}_laneline_type", 0)) in (1, 2):
                dividers.append(np.asarray(seg[f"{side}_laneline"], dtype=np.float64))
    lines(0, dividers, LINE_WIDTHS["divider"])
    areas = ann.get("area", [])
    lines(1, [np.asarray(a["points"], dtype=np.float64) for a in areas if int(a["category"]) == 2],
          LINE_WIDTHS["boundary"])
    polys = [fixed(np.asarray(a["points"], dtype=np.float64)) for a in areas if int(a["category"]) == 1]
    if polys:
        img = np.ascontiguousarray(out[2])
        cv2.fillPoly(img, polys, 255, cv2.LINE_8, shift=_SHIFT)
        out[2] = img
    lines(3, [np.asarray(s["points"], dtype=np.float64) for s in ann.get("stop_line", [])],
          LINE_WIDTHS["stop_line"])
    return out


#: the rendered marking meshes that make up each channel of `rasterize_world`
WORLD_CHANNELS = {
    SemanticClass.LANE_DIVIDER_DASHED: 0, SemanticClass.LANE_DIVIDER_SOLID: 0,
    SemanticClass.ROAD_BOUNDARY: 1, SemanticClass.PED_CROSSING: 2, SemanticClass.STOP_LINE: 3,
}


def rasterize_world(world, world_SE3_ego: np.ndarray, *, resolution: float = 0.25, x_range=(-51.2, 51.2),
                    y_range=(-25.6, 25.6)) -> np.ndarray:
    """(4, H, W) uint8 raster of the **rendered** marking geometry of one frame, in the ego frame.

    The triangles of the static divider (dashed and solid, with their 3 m / 6 m dash phase),
    curb, crosswalk-bar and stop-line meshes of ``world`` (a `simdata.render.world.World`) are
    moved into the ego frame and filled top-down: exactly what the cameras see painted on the
    ground, so it is the target IPM is compared against. Same grid as `rasterize`.

    Args:
        world: the segment's render world (``SegmentRenderer.world``).
        world_SE3_ego: (4, 4) the frame's pose.

    Returns:
        uint8 (4, H, W), 0 or 255.
    """
    H, W = grid_shape(resolution, x_range, y_range)
    out = np.zeros((len(CHANNELS), H, W), dtype=np.uint8)
    R, t = world_SE3_ego[:3, :3], world_SE3_ego[:3, 3]
    scale = 1 << _SHIFT
    margin = 2.0  # metres: triangles straddling the range edge are kept and clipped by the raster
    for part in world.parts:
        ch = WORLD_CHANNELS.get(part.semantic)
        if ch is None or part.dynamic or len(part.faces) == 0:
            continue
        v_ego = (np.asarray(part.vertices, dtype=np.float64) - t) @ R  # R^T (p - t)
        tri = v_ego[np.asarray(part.faces)]  # (M, 3, 3)
        inside = ((tri[:, :, 0].max(1) > x_range[0] - margin) & (tri[:, :, 0].min(1) < x_range[1] + margin)
                  & (tri[:, :, 1].max(1) > y_range[0] - margin) & (tri[:, :, 1].min(1) < y_range[1] + margin))
        tri = tri[inside]
        if not len(tri):
            continue
        px = np.rint(ego_to_pixel(tri.reshape(-1, 3), resolution, x_range, y_range) * scale).astype(np.int32)
        img = np.ascontiguousarray(out[ch])
        cv2.fillPoly(img, list(px.reshape(-1, 3, 1, 2)), 255, cv2.LINE_8, shift=_SHIFT)
        out[ch] = img
    return out


def bev_path(seg_dir, timestamp: int) -> Path:
    return Path(seg_dir) / "bev" / f"{timestamp}.png"


def write_bev(seg_dir, timestamp: int, raster: np.ndarray) -> Path:
    """Write ``seg_dir/bev/{ts}.png`` (RGBA = channels 0..3) atomically; returns the path."""
    raster = np.asarray(raster, dtype=np.uint8)
    if raster.ndim != 3 or raster.shape[0] != 4:
        raise ValueError(f"write_bev: expected a (4, H, W) raster, got {raster.shape}")
    bgra = np.ascontiguousarray(np.stack([raster[2], raster[1], raster[0], raster[3]], axis=-1))
    path = bev_path(seg_dir, timestamp)
    _atomic_write(path, _encode(".png", bgra))
    return path


def read_bev(path) -> np.ndarray:
    """(4, H, W) uint8 raster from a ``bev/{ts}.png`` written by :func:`write_bev`."""
    img = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if img is None or img.ndim != 3 or img.shape[2] != 4:
        raise ValueError(f"read_bev: {path} is not an RGBA PNG")
    return np.stack([img[..., 2], img[..., 1], img[..., 0], img[..., 3]])


def colourise_bev(raster: np.ndarray) -> np.ndarray:
    """(H, W, 3) uint8 RGB view: dark background, dividers white, boundary magenta, crossings
    cyan, stop lines red (later channels on top)."""
    H, W = raster.shape[1:]
    out = np.full((H, W, 3), 30, np.uint8)
    for ch, rgb in ((2, (0, 200, 255)), (0, (255, 255, 255)), (1, (255, 0, 255)), (3, (255, 40, 40))):
        out[raster[ch] > 0] = rgb
    return out


__all__ = ["CHANNELS", "LINE_WIDTHS", "bev_path", "colourise_bev", "ego_to_pixel", "grid_shape", "rasterize",
           "read_bev", "write_bev"]


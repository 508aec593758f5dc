"""The per-frame BEV road-structure raster: the exact target IPM is compared against.

A raster is ``(C, H, W)`` uint8, 255 = class present, one channel per ``CHANNELS`` entry, in the
ego frame (x forward, y left, metres). **A pixel is set when its centre lies inside the class's
footprint** (shapely ``contains_xy``): no line-drawing inflation, so a 0.15 m marking is exactly
as wide in the raster as on the road, up to the pixel pitch.

``rasterize_world(world_footprints(world), world_SE3_ego)`` (written when rendering) takes the
footprints of the **rendered** meshes: the static divider (dashed with its dash phase, solid, double yellow),
boundary-band, crosswalk-bar and stop-line triangles, united per channel once per segment. Vertical
faces (the sidewalk kerbs) have no footprint; the boundary band beside them carries the boundary.
``rasterize(ls_annotation)`` (no rendering) draws the ``annotation`` block of
``info/{ts}-ls.json`` instead:

====  ==============  =====================================================================
 ch   name            geometry of `rasterize` (widths are the paint rules', ``simdata.roadmap.paint``)
====  ==============  =====================================================================
 0    divider         every ``lane_segment`` left / right laneline of type solid or dashed,
                      ``MARKING_WIDTH`` = 0.15 m wide, continuous (the annotation carries no
                      dash phase)
 1    boundary        ``area`` category 2 (road boundary) polylines, ``BOUNDARY_BAND_WIDTH`` = 0.3 m,
                      centred (the annotation does not say which side the band is on)
 2    ped_crossing    ``area`` category 1 polygons, filled
 3    stop_line       ``stop_line`` segments, ``STOP_LINE_WIDTH`` = 0.4 m
====  ==============  =====================================================================

Grid convention: ``H = round((x_max - x_min) / resolution)``, ``W = round((y_max - y_min) /
resolution)``; **row 0 is the front** (x = ``x_max``), **column 0 is the left** (y = ``y_max``);
pixel ``(r, c)`` has its centre at ``x = x_max - (r + 0.5) res``, ``y = y_max - (c + 0.5) res``.
Defaults: ``RESOLUTION`` = 0.128 m/px over x in [-51.2, 51.2], y in [-25.6, 25.6] -> (4, 800, 400):
a quarter of hgeo's default 0.512 m BEV cell, so every cell holds 4 x 4 raster pixels whose
centres are exactly the points ``hgeo.data.ipm.ipm`` samples (``ipm_supersample = 4``).
On graded roads the ego-frame grid point ``(x, y, 0)`` is moved to the world and the footprint
is tested there (a vertical projection in the world; off by ``sin(pitch) * height`` where the
ground curves away from the ego plane, centimetres).

Files: ``bev/{ts}.png``, an RGBA PNG (8 bit): R = divider, G = road_boundary, B = ped_crossing,
A = stop_line (``write_bev`` / ``read_bev`` round-trip exactly; ``raster_resolution`` recovers
the resolution of a raster read back).
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import shapely
from shapely.ops import unary_union

from simdata.files import atomic_write
from simdata.layout import bev_path
from simdata.roadmap.paint import BOUNDARY_BAND_WIDTH, MARKING_WIDTH, STOP_LINE_WIDTH
from simdata.semantics import SemanticClass

CHANNELS = ("divider", "road_boundary", "ped_crossing", "stop_line")
LINE_WIDTHS = {"divider": MARKING_WIDTH, "road_boundary": BOUNDARY_BAND_WIDTH, "stop_line": STOP_LINE_WIDTH}
RESOLUTION = 0.128          # m/px
X_RANGE = (-51.2, 51.2)     # m, ego x (forward): the BEV crop of the annotation and the raster
Y_RANGE = (-25.6, 25.6)     # m, ego y (left)


def grid_shape(resolution: float = RESOLUTION, x_range=X_RANGE, y_range=Y_RANGE) -> tuple[int, int]:
    """(H, W) of the raster."""
    return (round((x_range[1] - x_range[0]) / resolution),
            round((y_range[1] - y_range[0]) / resolution))


def raster_resolution(shape: tuple[int, ...], x_range=X_RANGE, y_range=Y_RANGE) -> float:
    """The m/px of a raster of ``shape`` ``(..., H, W)`` over the given extent.

    Raises:
        ValueError: when H and W imply different resolutions (a raster of another extent).
    """
    H, W = shape[-2:]
    rx, ry = (x_range[1] - x_range[0]) / H, (y_range[1] - y_range[0]) / W
    if abs(rx - ry) > 1e-6 * max(rx, ry):
        raise ValueError(f"BEV raster of shape {tuple(shape)} does not cover x {x_range} by y {y_range} "
                         f"at one resolution ({rx:.4f} vs {ry:.4f} m/px)")
    return rx


def pixel_centres(resolution: float = RESOLUTION, x_range=X_RANGE, y_range=Y_RANGE) -> np.ndarray:
    """(H, W, 2) ego ``(x, y)`` of every pixel centre."""
    H, W = grid_shape(resolution, x_range, y_range)
    x = x_range[1] - (np.arange(H) + 0.5) * resolution
    y = y_range[1] - (np.arange(W) + 0.5) * resolution
    xx, yy = np.meshgrid(x, y, indexing="ij")
    return np.stack([xx, yy], axis=-1)


def _fill(footprints: dict[int, object], xy: np.ndarray) -> np.ndarray:
    """(C, H, W) uint8: 255 where the point ``xy[h, w]`` lies inside ``footprints[ch]``."""
    H, W = xy.shape[:2]
    out = np.zeros((len(CHANNELS), H, W), dtype=np.uint8)
    flat = xy.reshape(-1, 2)
    for ch, geom in footprints.items():
        if geom is None or geom.is_empty:
            continue
        shapely.prepare(geom)  # a no-op when already prepared
        x0, y0, x1, y1 = geom.bounds
        near = (flat[:, 0] >= x0) & (flat[:, 0] <= x1) & (flat[:, 1] >= y0) & (flat[:, 1] <= y1)
        hit = np.zeros(len(flat), dtype=bool)
        hit[near] = shapely.contains_xy(geom, flat[near, 0], flat[near, 1])
        out[ch] = hit.reshape(H, W) * np.uint8(255)
    return out


def _lines(polylines, width: float):
    lines = [shapely.LineString(np.asarray(p, np.float64)[:, :2]) for p in polylines if len(p) >= 2]
    return unary_union([ln.buffer(width / 2, cap_style="flat") for ln in lines if ln.length > 0]) if lines else None


def annotation_footprints(lanesegment_annotation: dict) -> dict[int, object]:
    """Per-channel shapely footprints (ego frame) of a ``-ls.json`` ``annotation`` (module table)."""
    ann = lanesegment_annotation
    dividers = [seg[f"{side}_laneline"] for seg in ann.get("lane_segment", []) for side in ("left", "right")
                if int(seg.get(f"{side}_laneline_type", 0)) in (1, 2)]
    areas = ann.get("area", [])
    crossings = [shapely.Polygon(np.asarray(a["points"], np.float64)[:, :2]).buffer(0)
                 for a in areas if int(a["category"]) == 1 and len(a["points"]) >= 3]
    return {0: _lines(dividers, LINE_WIDTHS["divider"]),
            1: _lines([a["points"] for a in areas if int(a["category"]) == 2], LINE_WIDTHS["road_boundary"]),
            2: unary_union(crossings) if crossings else None,
            3: _lines([s["points"] for s in ann.get("stop_line", [])], LINE_WIDTHS["stop_line"])}


def rasterize(lanesegment_annotation: dict, *, resolution: float = RESOLUTION, x_range=X_RANGE,
              y_range=Y_RANGE) -> np.ndarray:
    """(4, H, W) uint8 raster of one frame's ``-ls.json`` ``annotation`` (see the module docstring)."""
    return _fill(annotation_footprints(lanesegment_annotation), pixel_centres(resolution, x_range, y_range))


#: the rendered marking meshes that make up each channel of `rasterize_world`
WORLD_CHANNELS = {
    SemanticClass.LANE_DIVIDER_DASHED: 0, SemanticClass.LANE_DIVIDER_SOLID: 0,
    SemanticClass.ROAD_BOUNDARY: 1, SemanticClass.PED_CROSSING: 2, SemanticClass.STOP_LINE: 3,
}

def world_footprints(world) -> dict[int, object]:
    """Per-channel shapely footprints (world xy) of the static marking meshes of ``world`` (a
    `simdata.render.world.World`): the union of their non-degenerate triangles. Build them once per
    segment and pass them to `rasterize_world` for every frame."""
    tris: dict[int, list] = {}
    for part in world.parts:
        ch = WORLD_CHANNELS.get(part.semantic)
        if ch is None or part.dynamic or len(part.faces) == 0:
            continue
        tri = np.asarray(part.vertices, dtype=np.float64)[np.asarray(part.faces)][:, :, :2]
        polys = shapely.polygons(tri)
        tris.setdefault(ch, []).extend(polys[shapely.area(polys) > 1e-9])
    return {ch: unary_union(p) for ch, p in tris.items() if len(p)}


def rasterize_world(footprints: dict[int, object], world_SE3_ego: np.ndarray, *, resolution: float = RESOLUTION,
                    x_range=X_RANGE, y_range=Y_RANGE) -> np.ndarray:
    """(4, H, W) uint8 raster of the **rendered** marking geometry of one frame, in the ego frame.

    Exactly what the cameras see painted on the ground (dash phase included): the target IPM is
    compared against. Same grid and pixel-centre rule as `rasterize` (module docstring).

    Args:
        footprints: `world_footprints` of the segment's render world.
        world_SE3_ego: (4, 4) the frame's pose.

    Returns:
        uint8 (4, H, W), 0 or 255.
    """
    xy = pixel_centres(resolution, x_range, y_range)
    T = np.asarray(world_SE3_ego, dtype=np.float64)
    xy_world = xy @ T[:2, :2].T + T[:2, 3]  # ego (x, y, 0) -> world x, y
    return _fill(footprints, xy_world)


def write_bev(seg_dir, timestamp: int, raster: np.ndarray) -> Path:
    """Write ``seg_dir/bev/{ts}.png`` (RGBA = channels 0..3) atomically; returns the path."""
    raster = np.asarray(raster, dtype=np.uint8)
    if raster.ndim != 3 or raster.shape[0] != 4:
        raise ValueError(f"write_bev: expected a (4, H, W) raster, got {raster.shape}")
    bgra = np.ascontiguousarray(np.stack([raster[2], raster[1], raster[0], raster[3]], axis=-1))
    path = bev_path(seg_dir, timestamp)
    ok, png = cv2.imencode(".png", bgra)
    if not ok:
        raise RuntimeError(f"write_bev: OpenCV could not encode a raster of shape {raster.shape}")
    atomic_write(path, png.tobytes())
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


__all__ = ["CHANNELS", "LINE_WIDTHS", "RESOLUTION", "X_RANGE", "Y_RANGE", "annotation_footprints", "bev_path",
           "colourise_bev", "grid_shape", "pixel_centres", "raster_resolution", "rasterize",
           "rasterize_world", "read_bev", "world_footprints", "write_bev"]


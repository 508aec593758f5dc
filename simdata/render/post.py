"""From the path tracer's linear RGB to the 8-bit image a camera writes: depth haze and the
camera effects of the varied look (the segment's auto-exposure gain, each camera's exposure,
white balance, vignetting and sensor noise).

The plain look is :func:`linear_to_srgb8` alone. Labels and depth are never touched.
"""

from __future__ import annotations

import functools
import zlib

import numpy as np

#: metres: the distance the haze assumes for sky pixels (depth 0)
SKY_DISTANCE = 1000.0


def linear_to_srgb8(x: np.ndarray) -> np.ndarray:
    """Linear RGB (any shape, clipped to [0, 1]) -> sRGB uint8."""
    x = np.clip(np.nan_to_num(np.asarray(x, dtype=np.float32), nan=0.0), 0.0, 1.0)
    y = np.where(x <= 0.0031308, 12.92 * x, 1.055 * np.power(x, 1 / 2.4) - 0.055)
    return np.clip(np.rint(y * 255.0), 0, 255).astype(np.uint8)


def haze(linear: np.ndarray, depth: np.ndarray, extinction: float, colour) -> np.ndarray:
    """Beer-Lambert haze: ``I T + A (1 - T)``, ``T = exp(-extinction * d)``.

    Args:
        linear: (H, W, 3) linear RGB.
        depth: (H, W) camera z, metres (0 = sky, taken as ``SKY_DISTANCE``).
        extinction: 1/m.
        colour: (3,) linear RGB ``A``.

    Returns:
        (H, W, 3) float32.
    """
    if linear.shape[:2] != depth.shape:
        raise ValueError(f"linear (H, W, 3) and depth (H, W) must match, got {linear.shape} and {depth.shape}")
    d = np.where(depth > 0, depth, SKY_DISTANCE).astype(np.float32)
    t = np.exp(-float(extinction) * d)[..., None]
    return (linear * t + np.asarray(colour, np.float32) * (1.0 - t)).astype(np.float32)


@functools.lru_cache(maxsize=32)
def vignette(height: int, width: int, strength: float) -> np.ndarray:
    """(H, W) gain ``1 - strength * r^2``, ``r`` = distance from the centre over the half diagonal
    (cached: one array per size and strength, never written to)."""
    v, u = np.mgrid[0:height, 0:width].astype(np.float32)
    cy, cx = height / 2.0, width / 2.0
    r2 = ((u + 0.5 - cx) ** 2 + (v + 0.5 - cy) ** 2) / (cx * cx + cy * cy)
    return 1.0 - float(strength) * r2


#: linear -> sRGB 8-bit table of the varied look (12-bit input steps; the plain look computes it exactly)
_LUT_STEPS = 4096
_SRGB_LUT = linear_to_srgb8(np.arange(_LUT_STEPS, dtype=np.float32) / (_LUT_STEPS - 1))
NOISE_MARGIN = 64  # pixels: the per-camera noise field is this much larger; frames pick an offset


def srgb8_fast(x: np.ndarray) -> np.ndarray:
    """:func:`linear_to_srgb8` through a 4096-entry table (within one level of it, ~4x faster)."""
    idx = np.clip(np.asarray(x, np.float32) * np.float32(_LUT_STEPS - 1) + np.float32(0.5), 0, _LUT_STEPS - 1)
    return _SRGB_LUT[idx.astype(np.int32)]


@functools.lru_cache(maxsize=16)
def _noise_field(camera: str, height: int, width: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng([int(seed) & 0xFFFFFFFF, zlib.crc32(camera.encode())])
    return rng.standard_normal((height + NOISE_MARGIN, width + NOISE_MARGIN, 3), dtype=np.float32)


def sensor_noise(camera: str, height: int, width: int, segment_seed: int, frame_seed: int) -> np.ndarray:
    """(H, W, 3) unit Gaussian noise of one camera and frame: a window of the camera's field
    (drawn once per segment) at an offset drawn from the frame seed, so it changes every frame."""
    field = _noise_field(camera, height, width, segment_seed)
    oy, ox = np.random.default_rng([int(frame_seed) & 0xFFFFFFFF, zlib.crc32(camera.encode())]).integers(
        0, NOISE_MARGIN, 2)
    return field[oy:oy + height, ox:ox + width]


def finish(linear: np.ndarray, depth: np.ndarray, look, camera: str, seed: int) -> np.ndarray:
    """One camera's 8-bit image under ``look`` (an ``Appearance``).

    Args:
        linear: (H, W, 3) linear RGB.
        depth: (H, W) camera z, metres.
        look: the segment's ``Appearance``; a plain look gives ``linear_to_srgb8(linear)``.
        camera: the camera's name (its ``CameraEffects`` and noise stream).
        seed: the frame's seed (the sensor noise changes per frame, reproducibly).

    Returns:
        (H, W, 3) uint8 sRGB.
    """
    if not look.varied:
        return linear_to_srgb8(linear)
    x = np.asarray(linear, np.float32)
    if look.haze > 0:
        x = haze(x, depth, look.haze, look.haze_colour)
    fx = look.camera(camera)
    gain = np.float32(look.auto_exposure * 2.0 ** fx.exposure_ev) * np.asarray(fx.white_balance, np.float32)
    if fx.vignetting > 0:
        x = x * (vignette(x.shape[0], x.shape[1], float(fx.vignetting))[..., None] * gain)
    else:
        x = x * gain
    if fx.noise > 0:  # in 8-bit sRGB levels, applied before the table: one rounding only
        levels = srgb8_fast(x).astype(np.float32)
        levels += np.float32(fx.noise) * sensor_noise(camera, x.shape[0], x.shape[1], look.texture_seed, seed)
        return np.clip(np.rint(levels), 0, 255).astype(np.uint8)
    return srgb8_fast(x)


__all__ = ["SKY_DISTANCE", "finish", "haze", "linear_to_srgb8", "sensor_noise", "srgb8_fast", "vignette"]

"""Procedural reflectance textures of the varied look: asphalt, worn paint, concrete, grass.

Every texture is an ``(h, w, 3)`` float32 *linear* reflectance image that tiles seamlessly
(the noise is filtered in the Fourier domain; cracks and joints are drawn wrapped), drawn from a
numpy ``Generator`` alone (same seed, same texture). Rows run along the texture's ``v``, columns
along ``u``.

* :func:`asphalt_lane`: one lane (``u`` 0 = left border .. 1 = right border, ``v`` = distance
  along / ``LANE_TILE_M``): multi-scale noise, aggregate speckle, tyre wear (lighter wheel
  paths, an oil-darkened middle), patches and cracks.
* :func:`asphalt_area`: junction surfaces, mapped by world ``x, y`` / ``AREA_TILE_M``: noise,
  patches, cracks; slightly darker than the lanes.
* :func:`paint`: a marking's paint (``u`` across, ``v`` = distance / ``PAINT_TILE_M``): worn-away
  spots showing the asphalt, and a faded tint.
* :func:`concrete`: sidewalk slabs (world ``x, y`` / ``SLAB_TILE_M``), :func:`grass`: the terrain.
"""

from __future__ import annotations

import cv2
import numpy as np

LANE_TILE_M = 16.0   # metres of lane per texture repeat
AREA_TILE_M = 12.0   # junction asphalt repeat, metres
PAINT_TILE_M = 6.0   # paint-wear repeat along a marking, metres
SLAB_TILE_M = 6.0    # sidewalk texture repeat (4 x 4 slabs of 1.5 m)
GRASS_TILE_M = 24.0


def fractal_noise(rng: np.random.Generator, shape: tuple[int, int], beta: float = 1.6) -> np.ndarray:
    """Periodic noise with a ``1 / f^beta`` amplitude spectrum, zero mean, unit std.

    Args:
        shape: (h, w).
        beta: spectral slope (larger: smoother).

    Returns:
        (h, w) float32.
    """
    h, w = shape
    spec = np.fft.rfft2(rng.standard_normal((h, w)))
    fy = np.fft.fftfreq(h)[:, None] * h
    fx = np.fft.rfftfreq(w)[None, :] * w
    k = np.sqrt(fx ** 2 + fy ** 2)
    k[0, 0] = 1.0
    spec = spec / k ** beta
    spec[0, 0] = 0.0
    out = np.fft.irfft2(spec, s=(h, w))
    return ((out - out.mean()) / (out.std() + 1e-9)).astype(np.float32)


def _wrapped_polyline(mask: np.ndarray, pts: np.ndarray, value: float, thickness: int) -> None:
    """Draw ``pts`` (N, 2) (x, y pixels) on ``mask`` and its copies one period away (seamless tiles)."""
    h, w = mask.shape
    for dx in (-w, 0, w):
        for dy in (-h, 0, h):
            cv2.polylines(mask, [np.rint(pts + (dx, dy)).astype(np.int32)], False, float(value), thickness,
                          lineType=cv2.LINE_AA)


def _cracks(rng, mask: np.ndarray, count: int, step: float) -> None:
    h, w = mask.shape
    for _ in range(count):
        n = int(rng.integers(8, 30))
        heading = rng.uniform(0, 2 * np.pi)
        turns = np.cumsum(rng.normal(0.0, 0.5, n))
        d = np.column_stack([np.cos(heading + turns), np.sin(heading + turns)]) * step
        pts = rng.uniform((0, 0), (w, h)) + np.cumsum(d, axis=0)
        _wrapped_polyline(mask, pts, 1.0, 1)


def _patches(rng, img: np.ndarray, count: int, tone_spread: float) -> None:
    """Rectangular repairs of another tone with a darker sealed border (in place, wrapped)."""
    h, w = img.shape
    for _ in range(count):
        ph, pw = int(rng.uniform(0.08, 0.35) * h), int(rng.uniform(0.25, 1.0) * w)
        y0, x0 = int(rng.integers(0, h)), int(rng.integers(0, w))
        ys, xs = np.arange(y0, y0 + ph) % h, np.arange(x0, x0 + pw) % w
        f = 1.0 + float(rng.choice([-1.0, 1.0]) * rng.uniform(0.3, 1.0) * tone_spread)
        img[np.ix_(ys, xs)] *= f
        for edge in (ys[:2], ys[-2:]):
            img[np.ix_(edge, xs)] *= 0.75
        for edge in (xs[:2], xs[-2:]):
            img[np.ix_(ys, edge)] *= 0.75


def _rgb(grey: np.ndarray, tint) -> np.ndarray:
    return np.clip(grey[..., None] * np.asarray(tint, np.float32)[None, None, :], 0.0, 1.0).astype(np.float32)


def asphalt_lane(rng: np.random.Generator, tone, strength: float, size: tuple[int, int] = (1024, 96)) -> np.ndarray:
    """One lane's asphalt (see the module docstring).

    Args:
        tone: (3,) mean linear reflectance.
        strength: 0 (uniform) .. 1 (old, patched, cracked road).
        size: (rows along v, columns across u).

    Returns:
        (rows, cols, 3) float32.
    """
    h, w = size
    s = float(strength)
    grey = 1.0 + s * (0.18 * fractal_noise(rng, (h, w), 2.2) + 0.1 * fractal_noise(rng, (h, w), 0.6))
    u = (np.arange(w) + 0.5) / w
    wheel = np.exp(-0.5 * ((np.minimum(np.abs(u - 0.27), np.abs(u - 0.73))) / 0.06) ** 2)
    oil = np.exp(-0.5 * ((u - 0.5) / 0.07) ** 2)
    grey *= (1.0 + s * (0.12 * wheel - 0.18 * oil))[None, :]
    _patches(rng, grey, int(rng.poisson(1.5 * s)), 0.2)
    cracks = np.zeros((h, w), np.float32)
    _cracks(rng, cracks, int(rng.poisson(6 * s)), 3.0)
    grey *= 1.0 - 0.5 * cracks
    return _rgb(np.clip(grey, 0.3, 2.0), tone)


def asphalt_area(rng: np.random.Generator, tone, strength: float, size: int = 384) -> np.ndarray:
    """Junction asphalt (world x, y / ``AREA_TILE_M``), about 8 % darker than the lanes."""
    s = float(strength)
    grey = 0.92 * (1.0 + s * (0.2 * fractal_noise(rng, (size, size), 2.2)
                              + 0.1 * fractal_noise(rng, (size, size), 0.6)))
    _patches(rng, grey, int(rng.poisson(2.0 * s)), 0.2)
    cracks = np.zeros((size, size), np.float32)
    _cracks(rng, cracks, int(rng.poisson(8 * s)), 3.0)
    grey *= 1.0 - 0.5 * cracks
    return _rgb(np.clip(grey, 0.3, 2.0), tone)


def paint(rng: np.random.Generator, colour, asphalt, wear: float, size: tuple[int, int] = (256, 16)) -> np.ndarray:
    """A marking's worn paint: spots where the asphalt shows through (about ``wear`` of the area
    at most, in blotches) and the remaining paint faded towards the asphalt by ``0.5 * wear``."""
    h, w = size
    wear = float(np.clip(wear, 0.0, 1.0))
    c, a = np.asarray(colour, np.float32), np.asarray(asphalt, np.float32)
    faded = (1 - 0.5 * wear) * c + 0.5 * wear * a
    n = fractal_noise(rng, (h, w), 2.0)
    gone = np.clip((n - np.quantile(n, 1.0 - wear) + 0.3) / 0.6, 0.0, 1.0) if wear > 0 else np.zeros((h, w))
    img = faded[None, None, :] * (1 - gone[..., None]) + a[None, None, :] * gone[..., None]
    return np.clip(img, 0.0, 1.0).astype(np.float32)


def concrete(rng: np.random.Generator, tone, size: int = 256) -> np.ndarray:
    """Sidewalk slabs: concrete noise and dark joints every quarter tile (1.5 m)."""
    grey = 1.0 + 0.1 * fractal_noise(rng, (size, size), 1.8) + 0.04 * fractal_noise(rng, (size, size), 0.3)
    step = size // 4
    for k in range(4):
        grey[k * step:k * step + 2, :] *= 0.6
        grey[:, k * step:k * step + 2] *= 0.6
    for k in range(16):  # slab-to-slab tone
        y, x = divmod(k, 4)
        grey[y * step:(y + 1) * step, x * step:(x + 1) * step] *= float(rng.uniform(0.92, 1.08))
    return _rgb(np.clip(grey, 0.3, 2.0), tone)


def grass(rng: np.random.Generator, tone, size: int = 256) -> np.ndarray:
    """Terrain: large-scale green / dry blotches."""
    grey = 1.0 + 0.3 * fractal_noise(rng, (size, size), 2.4) + 0.1 * fractal_noise(rng, (size, size), 0.8)
    return _rgb(np.clip(grey, 0.3, 2.0), tone)


__all__ = ["AREA_TILE_M", "GRASS_TILE_M", "LANE_TILE_M", "PAINT_TILE_M", "SLAB_TILE_M", "asphalt_area",
           "asphalt_lane", "concrete", "fractal_noise", "grass", "paint"]

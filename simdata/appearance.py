"""The look of a segment: lighting, weather, materials, vehicles and camera effects, sampled once
per segment from its seed (no renderer needed: numpy only).

Two styles:

* ``plain`` (:func:`appearance`): the original seeded look: a flat asphalt grey, uniform paint
  with an optional wear tint, random HSV box cars, a sun between 15 and 75 degrees, a clean camera.
* ``varied`` (:func:`sample_look`): the ``[appearance]`` ranges of a preset (a named look in
  ``scenes/looks/``): sun from a time of day (dusk included), overcast skies without a sun, wet
  roads, depth haze, procedural asphalt and worn paint, shaped vehicles from a palette, parked
  cars, and per-camera exposure, white balance, vignetting, noise and JPEG quality.

Everything here is a plain value; ``simdata.render`` turns it into meshes, materials and post-processing.
"""

from __future__ import annotations

import math
import zlib
from dataclasses import dataclass

import numpy as np

from simdata.config import AppearanceConfig

VEHICLE_POOLS = 8  # car paints per segment (simdata.render.vehicles.VEHICLE_POOLS)
#: linear RGB car paints with their share of the fleet
PALETTES = {
    "realistic": (
        ((0.72, 0.72, 0.71), 0.22), ((0.025, 0.025, 0.028), 0.18), ((0.09, 0.09, 0.095), 0.14),
        ((0.38, 0.39, 0.41), 0.16), ((0.03, 0.05, 0.13), 0.08), ((0.25, 0.03, 0.03), 0.07),
        ((0.45, 0.40, 0.30), 0.04), ((0.04, 0.09, 0.05), 0.04), ((0.08, 0.20, 0.50), 0.04),
        ((0.15, 0.08, 0.04), 0.03),
    ),
    "vivid": (
        ((0.80, 0.60, 0.02), 0.2), ((0.85, 0.30, 0.02), 0.15), ((0.35, 0.75, 0.05), 0.15),
        ((0.70, 0.05, 0.50), 0.15), ((0.05, 0.60, 0.70), 0.15), ((0.30, 0.05, 0.60), 0.1),
        ((0.90, 0.35, 0.50), 0.1),
    ),
}
#: the segment seed's sub-stream of the varied look (the plain look uses 0xA77E)
LOOK_STREAM = 0x100C


@dataclass(frozen=True)
class CameraEffects:
    """Post-processing of one camera for one segment (written to the frame's ``sensor`` block).

    Attributes:
        exposure_ev: exposure change, stops (linear RGB times ``2 ** exposure_ev``).
        white_balance: (r, g, b) gains on linear RGB.
        vignetting: corner darkening, 0 (none) .. 1 (black corners), ``1 - v * r^2`` falloff
            with ``r`` the distance from the centre over the half diagonal.
        noise: sensor noise sigma in 8-bit sRGB levels (Gaussian, seeded per frame and camera).
        jpeg_quality: JPEG quality of the written image.
    """

    exposure_ev: float = 0.0
    white_balance: tuple[float, float, float] = (1.0, 1.0, 1.0)
    vignetting: float = 0.0
    noise: float = 0.0
    jpeg_quality: int = 90

    def to_dict(self) -> dict:
        """JSON-friendly (rounded) values."""
        return {"exposure_ev": round(self.exposure_ev, 4), "white_balance": [round(g, 4) for g in self.white_balance],
                "vignetting": round(self.vignetting, 4), "noise": round(self.noise, 4),
                "jpeg_quality": int(self.jpeg_quality)}


@dataclass(frozen=True)
class Appearance:
    """Per-segment look, drawn from the segment seed (deterministic).

    Attributes:
        sun_azimuth_deg, sun_elevation_deg: sun direction (azimuth from world +x, counter-clockwise).
        sun_irradiance: directional sun (linear RGB); ``(0, 0, 0)`` in the varied style's
            overcast (no sun at all), dimmed in the plain style's.
        sky_radiance: constant environment (linear RGB).
        overcast: True for an overcast segment.
        asphalt: road reflectance.
        marking_wear: 0 (fresh) .. 1: paint blends towards the asphalt (plain: up to 0.5, uniform).
        vehicle_colours: ``VEHICLE_POOLS`` car paints.
        building_tone: base facade reflectance.
        style: ``plain`` (the original look; nothing below is used) or ``varied``.
        look: the look's name (``plain`` or a file of ``scenes/looks/``).
        hour: time of day (varied), hours.
        wet: True for a wet (glossy) road.
        wet_roughness: GGX roughness of the wet asphalt.
        haze: haze extinction, 1/m (0: none).
        haze_colour: linear RGB the haze fades to.
        asphalt_texture: strength 0..1 of the procedural asphalt.
        dash_missing: fraction of dashes almost entirely worn away.
        vehicle_classes: ``((class, weight), ...)`` body-shape mix.
        parked_cars: probability of a parked car per kerb-side slot.
        ground_tone, foliage_tones, building_tones, sidewalk_tone, kerb_tone: scenery reflectances.
        texture_seed: seed of the procedural textures, vehicle shapes and roadside variety.
        cameras: ``((camera name, CameraEffects), ...)`` (empty: a clean camera).
        auto_exposure: linear gain of every camera of the segment, as an auto-exposing camera
            partly makes up for dim light (overcast, dusk): :func:`auto_exposure`.
    """

    sun_azimuth_deg: float = 135.0
    sun_elevation_deg: float = 50.0
    sun_irradiance: tuple = (3.2, 3.0, 2.7)
    sky_radiance: tuple = (0.55, 0.7, 0.95)
    overcast: bool = False
    asphalt: tuple = (0.07, 0.07, 0.075)
    marking_wear: float = 0.0
    vehicle_colours: tuple = ((0.7, 0.7, 0.72), (0.05, 0.05, 0.06), (0.45, 0.04, 0.03), (0.1, 0.18, 0.4)) * 2
    building_tone: tuple = (0.35, 0.32, 0.3)
    style: str = "plain"
    look: str = "plain"
    hour: float = 12.0
    wet: bool = False
    wet_roughness: float = 0.0
    haze: float = 0.0
    haze_colour: tuple = (0.0, 0.0, 0.0)
    asphalt_texture: float = 0.0
    dash_missing: float = 0.0
    vehicle_classes: tuple = (("car", 1.0),)
    parked_cars: float = 0.0
    ground_tone: tuple = (0.09, 0.17, 0.05)
    foliage_tones: tuple = ((0.05, 0.14, 0.03),)
    building_tones: tuple = ((0.35, 0.32, 0.3),)
    sidewalk_tone: tuple = (0.32, 0.31, 0.29)
    kerb_tone: tuple = (0.4, 0.4, 0.38)
    texture_seed: int = 0
    cameras: tuple = ()
    auto_exposure: float = 1.0

    @property
    def varied(self) -> bool:
        """True for the varied style."""
        return self.style == "varied"

    def marking(self, base) -> tuple:
        w = self.marking_wear
        return tuple(float((1 - w) * b + w * a) for b, a in zip(base, self.asphalt))

    def camera(self, name: str) -> CameraEffects:
        """The effects of one camera (a clean camera when none were sampled)."""
        return dict(self.cameras).get(name, CameraEffects())


def appearance(seed: int | None) -> Appearance:
    """The plain seeded look of a segment (``None``: the fixed default look)."""
    if seed is None:
        return Appearance()
    rng = np.random.default_rng([int(seed) & 0xFFFFFFFF, 0xA77E])
    overcast = bool(rng.random() < 0.3)
    el = float(rng.uniform(15.0, 75.0))
    sun_scale = float(rng.uniform(0.15, 0.35)) if overcast else float(rng.uniform(0.8, 1.2))
    warm = float(rng.uniform(0.0, 0.15)) * (1.0 - el / 90.0)
    sun = tuple(3.1 * sun_scale * f for f in (1.0 + warm, 1.0, 1.0 - 1.5 * warm))
    sky = tuple(float(v) for v in (rng.uniform(0.85, 1.1) * np.array([0.75, 0.78, 0.82])
                                   if overcast else rng.uniform(0.85, 1.15) * np.array([0.5, 0.68, 0.98])))
    g = float(rng.uniform(0.045, 0.12))
    asphalt = (g, g, g * float(rng.uniform(1.0, 1.08)))
    wear = float(rng.uniform(0.0, 0.5)) if rng.random() < 0.5 else 0.0
    hsv = np.column_stack([rng.random(VEHICLE_POOLS), rng.uniform(0.0, 0.9, VEHICLE_POOLS),
                           rng.uniform(0.03, 0.8, VEHICLE_POOLS)])
    cars = tuple(tuple(float(c) for c in _hsv_to_rgb(*row)) for row in hsv)
    b = float(rng.uniform(0.2, 0.5))
    return Appearance(float(rng.uniform(0.0, 360.0)), el, sun, sky, overcast, asphalt, wear, cars,
                      (b, b * float(rng.uniform(0.85, 1.0)), b * float(rng.uniform(0.7, 1.0))))


def _hsv_to_rgb(h: float, s: float, v: float) -> tuple[float, float, float]:
    i = int(h * 6.0) % 6
    f = h * 6.0 - int(h * 6.0)
    p, q, t = v * (1 - s), v * (1 - s * f), v * (1 - s * (1 - f))
    return [(v, t, p), (q, v, p), (p, v, t), (p, q, v), (t, p, v), (v, p, q)][i]


def _smooth(x: float) -> float:
    x = min(max(x, 0.0), 1.0)
    return x * x * (3.0 - 2.0 * x)


def sun_position(hour: float, heading_deg: float) -> tuple[float, float]:
    """``(elevation, world azimuth)`` in degrees of the sun at ``hour`` (sunrise 6 h, sunset 19 h,
    60 degrees at noon; at least 1.5 degrees), with world +x pointing to compass ``heading_deg``."""
    elevation = max(1.5, 60.0 * math.sin(math.pi * (hour - 6.0) / 13.0))
    compass = 90.0 + 180.0 * (hour - 6.0) / 13.0  # east at sunrise, south at noon, west at sunset
    return elevation, float((heading_deg - compass) % 360.0)


def _tone(rng, base, spread) -> tuple[float, float, float]:
    return tuple(float(c * rng.uniform(1 - spread, 1 + spread)) for c in base)


#: the light a camera is exposed for: a 50-degree sun of 3.1 and a clear sky of 0.7
REFERENCE_LIGHT = 3.1 * math.sin(math.radians(50.0)) + math.pi * 0.7


def auto_exposure(sun_irradiance, sun_elevation_deg: float, sky_radiance) -> float:
    """Gain ``(REFERENCE_LIGHT / light) ** 0.7`` in [1, 4]: ``light`` = the mean sun irradiance on
    the ground + pi x the mean sky radiance (a camera makes up part of a dim scene, not all)."""
    light = float(np.mean(sun_irradiance)) * math.sin(math.radians(sun_elevation_deg)) \
        + math.pi * float(np.mean(sky_radiance))
    return float(np.clip((REFERENCE_LIGHT / max(light, 1e-3)) ** 0.7, 1.0, 4.0))


def sample_look(cfg: AppearanceConfig, seed: int, cameras: tuple[str, ...] = ()) -> Appearance:
    """The look of a segment: :func:`appearance` for ``look = "plain"``, else the varied look drawn
    from ``cfg``'s ranges with the segment seed (and, per camera, its name) alone.

    Args:
        cfg: the preset's ``[appearance]``.
        seed: the segment seed.
        cameras: the rig's camera names (each gets its own effects).

    Returns:
        the segment's :class:`Appearance`.
    """
    if cfg.plain:
        return appearance(seed)
    rng = np.random.default_rng([int(seed) & 0xFFFFFFFF, LOOK_STREAM])
    hour = float(cfg.hour.sample(rng))
    elevation, azimuth = sun_position(hour, float(cfg.sun_heading.sample(rng)))
    overcast = bool(rng.random() < cfg.overcast) if 0 < cfg.overcast < 1 else cfg.overcast >= 1
    wet = bool(rng.random() < cfg.wet) if 0 < cfg.wet < 1 else cfg.wet >= 1
    day = 0.2 + 0.8 * _smooth(elevation / 30.0)  # sky brightness from the sun height
    warm = 1.0 - _smooth(elevation / 25.0)       # 1 at the horizon, 0 above 25 degrees
    if overcast:
        sun = (0.0, 0.0, 0.0)
        sky = tuple(float(c * day * rng.uniform(0.9, 1.25)) for c in (0.80, 0.82, 0.86))
    else:
        strength = 3.1 * (0.35 + 0.65 * _smooth(elevation / 35.0)) * float(rng.uniform(0.85, 1.15))
        sun = (strength, strength * (1 - 0.35 * warm), strength * (1 - 0.7 * warm))
        clear = np.array([0.5, 0.68, 0.98]) * (1 - warm) + np.array([0.62, 0.45, 0.48]) * warm
        sky = tuple(float(c) for c in clear * day * rng.uniform(0.85, 1.15))
    g = float(cfg.asphalt_tone.sample(rng))
    asphalt = (g, g, g * float(rng.uniform(1.0, 1.06)))
    options, weights = zip(*PALETTES[cfg.vehicle_palette.sample(rng)])
    p = np.asarray(weights) / np.sum(weights)
    cars = tuple(_tone(rng, options[int(rng.choice(len(options), p=p))], 0.1) for _ in range(VEHICLE_POOLS))
    b = float(rng.uniform(0.2, 0.5))
    building = (b, b * float(rng.uniform(0.85, 1.0)), b * float(rng.uniform(0.7, 1.0)))
    buildings = tuple(_tone(rng, c, 0.15) for c in ((0.45, 0.42, 0.38), (0.3, 0.22, 0.18), (0.55, 0.55, 0.55)))
    dry = float(rng.uniform(0.0, 1.0))  # 0 lush green .. 1 dry
    ground = tuple(float(c) for c in np.array([0.07, 0.16, 0.04]) * (1 - dry) + np.array([0.2, 0.17, 0.09]) * dry)
    foliage = tuple(_tone(rng, c, 0.2) for c in ((0.05, 0.14, 0.03), (0.03, 0.09, 0.03), (0.09, 0.13, 0.04)))
    sidewalk = _tone(rng, (0.32, 0.31, 0.29), 0.2)
    kerb = _tone(rng, (0.42, 0.42, 0.4), 0.15)
    haze = float(cfg.haze.sample(rng))
    wear = float(cfg.paint_wear.sample(rng))
    texture = float(cfg.asphalt_texture.sample(rng))
    missing = float(cfg.dash_missing.sample(rng))
    parked = float(cfg.parked_cars.sample(rng))
    roughness = float(rng.uniform(0.04, 0.12)) if wet else 0.0
    texture_seed = int(rng.integers(0, 2**31 - 1))
    effects = []
    for name in cameras:  # each camera its own stream: the same camera gets the same effects in any rig
        crng = np.random.default_rng([int(seed) & 0xFFFFFFFF, LOOK_STREAM, zlib.crc32(name.encode())])
        wb = float(cfg.white_balance.sample(crng)), float(cfg.white_balance.sample(crng))
        effects.append((name, CameraEffects(
            exposure_ev=float(cfg.exposure.sample(crng)), white_balance=(1.0 + wb[0], 1.0, 1.0 + wb[1]),
            vignetting=float(cfg.vignetting.sample(crng)), noise=float(cfg.noise.sample(crng)),
            jpeg_quality=int(cfg.jpeg_quality.sample(crng)))))
    return Appearance(
        sun_azimuth_deg=azimuth, sun_elevation_deg=elevation, sun_irradiance=sun, sky_radiance=sky,
        overcast=overcast, asphalt=asphalt, marking_wear=wear, vehicle_colours=cars, building_tone=building,
        style="varied", look=cfg.look, hour=hour, wet=wet, wet_roughness=roughness, haze=haze,
        haze_colour=tuple(float(c) * 0.9 for c in sky), asphalt_texture=texture, dash_missing=missing,
        vehicle_classes=tuple(zip(cfg.vehicle_classes.options, cfg.vehicle_classes.weights)),
        parked_cars=parked, ground_tone=ground, foliage_tones=foliage, building_tones=buildings,
        sidewalk_tone=sidewalk, kerb_tone=kerb, texture_seed=texture_seed, cameras=tuple(effects),
        auto_exposure=auto_exposure(sun, elevation, sky))


__all__ = ["LOOK_STREAM", "PALETTES", "Appearance", "CameraEffects", "appearance", "auto_exposure", "sample_look",
           "sun_position"]

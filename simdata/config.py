"""Scene presets: the TOML schema, its validation, and per-segment sampling.

A preset (``scenes/<name>.toml``) describes a *distribution* of road scenes. Values are
either fixed (``lanes = 2``) or inclusive ranges (``lanes = [1, 3]``); categorical values
are a string, a list of strings (uniform) or a ``{name = weight}`` table. Loading checks
every key; :func:`sample_segment` resolves one concrete :class:`SegmentParams` per
segment from a seeded ``numpy.random.Generator``.

Errors are :class:`ConfigError` and name the file, the key path and what was expected::

    scenes/bad.toml: road.lane_width: expected a number or [min, max] in [2.5, 5.0], got "wide"
"""

from __future__ import annotations

import tomllib
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

SCENES_DIR = Path(__file__).resolve().parent / "scenes"  # shipped in the package; ./scenes links here
#: seconds: SUMO's simulation step (``simdata.drive.STEP_LENGTH``); frames are sampled on steps
SIM_STEP_S = 0.1

FAMILIES = (
    "straight", "curve", "t_junction", "crossroad", "grid",
    "roundabout", "highway_merge", "fork", "random",
)
JUNCTION_TYPES = ("traffic_light", "priority", "right_before_left")
FORK_KINDS = ("off_ramp", "split")
CAMERA_RIGS = ("nuscenes", "av2")  # simdata.rig.RIG_SUBSETS: subset_B, subset_A
#: metres before the first junction / feature of the ego's route where a drive starts (default range)
EGO_START_M = (10.0, 40.0)


class ConfigError(ValueError):
    """A preset could not be read or does not match the schema."""


# --------------------------------------------------------------------------- value types


@dataclass(frozen=True)
class Range:
    """An inclusive numeric range ``[low, high]``; ``low == high`` is a fixed value.

    Attributes:
        low: smallest value.
        high: largest value.
        integer: sample integers (``lanes``) instead of floats (``lane_width``).
    """

    low: float
    high: float
    integer: bool = False

    def sample(self, rng: np.random.Generator) -> float | int:
        """One value drawn uniformly from the range (a fixed range consumes no randomness)."""
        if self.low == self.high:
            return int(self.low) if self.integer else float(self.low)
        if self.integer:
            return int(rng.integers(int(self.low), int(self.high) + 1))
        return float(rng.uniform(self.low, self.high))


@dataclass(frozen=True)
class Choice:
    """A weighted categorical choice among strings.

    Attributes:
        options: the names to choose from.
        weights: non-negative weights, same length, positive sum (normalised on sampling).
    """

    options: tuple[str, ...]
    weights: tuple[float, ...]

    def sample(self, rng: np.random.Generator) -> str:
        """One option drawn with probability proportional to its weight."""
        if len(self.options) == 1:
            return self.options[0]
        p = np.asarray(self.weights, dtype=np.float64)
        return self.options[int(rng.choice(len(self.options), p=p / p.sum()))]


def _flip(p: float, rng: np.random.Generator) -> bool:
    """True with probability ``p`` (0 and 1 consume no randomness)."""
    if p <= 0.0 or p >= 1.0:
        return p >= 1.0
    return bool(rng.random() < p)


# --------------------------------------------------------------------------- table reader


def _show(value: Any) -> str:
    return f'"{value}"' if isinstance(value, str) else repr(value)


def _is_number(value: Any) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool)


class _Table:
    """Reads one TOML table, remembering the file and key path for error messages.

    Every ``get_*`` marks its key as known; :meth:`done` rejects the remaining keys.
    """

    def __init__(self, data: Any, path: str, source: str):
        if not isinstance(data, dict):
            raise ConfigError(f"{source}: {path}: expected a table, got {_show(data)}")
        self.data, self.path, self.source = data, path, source
        self.seen: set[str] = set()

    def key(self, name: str) -> str:
        return f"{self.path}.{name}" if self.path else name

    def fail(self, key: str, expected: str, got: Any) -> ConfigError:
        return ConfigError(f"{self.source}: {key}: expected {expected}, got {_show(got)}")

    def _raw(self, name: str, default: Any) -> Any:
        self.seen.add(name)
        return self.data.get(name, default)

    def sub(self, name: str) -> _Table:
        return _Table(self._raw(name, {}), self.key(name), self.source)

    def get_range(self, name: str, default: float | list, lo: float, hi: float,
                  integer: bool = False) -> Range:
        value = self._raw(name, default)
        kind = "an integer" if integer else "a number"
        bounds = f"[{int(lo)}, {int(hi)}]" if integer else f"[{float(lo)!r}, {float(hi)!r}]"
        expected = f"{kind} or [min, max] in {bounds}"
        pair = value if isinstance(value, list) else [value, value]
        if len(pair) != 2:
            raise self.fail(self.key(name), expected, value)
        for i, v in enumerate(pair):
            ok = isinstance(v, int) and not isinstance(v, bool) if integer else _is_number(v)
            if not ok or not lo <= v <= hi:
                key = self.key(name) + (f"[{i}]" if isinstance(value, list) else "")
                raise self.fail(key, expected, v)
        if pair[0] > pair[1]:
            raise self.fail(self.key(name), f"[min, max] with min <= max in {bounds}", value)
        return Range(pair[0], pair[1], integer)

    def get_choice(self, name: str, default: str | list | dict, allowed: tuple[str, ...]) -> Choice:
        value = self._raw(name, default)
        expected = f"one of {', '.join(allowed)} (a name, a list of names or a {{name = weight}} table)"
        if isinstance(value, str):
            value = [value]
        if isinstance(value, list):
            value = {v: 1.0 for v in value} if all(isinstance(v, str) for v in value) else value
        if not isinstance(value, dict) or not value:
            raise self.fail(self.key(name), expected, value)
        for option, weight in value.items():
            if option not in allowed:
                raise self.fail(self.key(name), expected, option)
            if not _is_number(weight) or weight < 0:
                raise self.fail(f"{self.key(name)}.{option}", "a weight >= 0", weight)
        if sum(value.values()) <= 0:
            raise self.fail(self.key(name), "weights with a positive sum", value)
        return Choice(tuple(value), tuple(float(w) for w in value.values()))

    def get_probability(self, name: str, default: bool | float) -> float:
        value = self._raw(name, default)
        if isinstance(value, bool):
            return 1.0 if value else 0.0
        if not _is_number(value) or not 0.0 <= value <= 1.0:
            raise self.fail(self.key(name), "true, false or a probability in [0, 1]", value)
        return float(value)

    def get_bool(self, name: str, default: bool) -> bool:
        value = self._raw(name, default)
        if not isinstance(value, bool):
            raise self.fail(self.key(name), "true or false", value)
        return value

    def get_number(self, name: str, default: float, lo: float, hi: float, integer: bool = False) -> float:
        value = self._raw(name, default)
        ok = isinstance(value, int) and not isinstance(value, bool) if integer else _is_number(value)
        if not ok or not lo <= value <= hi:
            bounds = f"[{int(lo)}, {int(hi)}]" if integer else f"[{float(lo)!r}, {float(hi)!r}]"
            raise self.fail(self.key(name), f"{'an integer' if integer else 'a number'} in {bounds}", value)
        return int(value) if integer else float(value)

    def get_str(self, name: str, default: str, allowed: tuple[str, ...] | None = None) -> str:
        value = self._raw(name, default)
        if not isinstance(value, str) or (allowed is not None and value not in allowed):
            raise self.fail(self.key(name), f"one of {', '.join(allowed)}" if allowed else "a string", value)
        return value

    def done(self) -> None:
        for name in self.data:
            if name not in self.seen:
                raise ConfigError(f"{self.source}: {self.key(name)}: unknown key "
                                  f"(expected one of {', '.join(sorted(self.seen))})")


# --------------------------------------------------------------------------- per-family layouts
# Each family table has a config class (ranges) whose ``sample`` returns a layout (values).


@dataclass(frozen=True)
class StraightLayout:
    """Attributes:
        lane_drop: the road loses one lane half-way (the approach has one lane more).
    """

    lane_drop: bool


@dataclass(frozen=True)
class StraightConfig:
    """``[straight]``. Attributes:
        lane_drop: probability (or bool) that the road loses a lane half-way.
    """

    lane_drop: float = 0.5

    @classmethod
    def read(cls, t: _Table) -> StraightConfig:
        return cls(t.get_probability("lane_drop", 0.5))

    def sample(self, rng: np.random.Generator) -> StraightLayout:
        return StraightLayout(_flip(self.lane_drop, rng))


@dataclass(frozen=True)
class CurveLayout:
    """Attributes:
        radius: arc radius, m.
        angle: turning angle of each arc, degrees.
        s_bend: a second arc bends back the other way.
        left: the first arc turns left.
    """

    radius: float
    angle: float
    s_bend: bool
    left: bool


@dataclass(frozen=True)
class CurveConfig:
    """``[curve]``. Attributes:
        radius: arc radius range, m.
        angle: turning angle range of each arc, degrees.
        s_bend: probability of an S-bend (two opposite arcs).
    """

    radius: Range = Range(40.0, 200.0)
    angle: Range = Range(30.0, 90.0)
    s_bend: float = 0.5

    @classmethod
    def read(cls, t: _Table) -> CurveConfig:
        return cls(t.get_range("radius", [40.0, 200.0], 15.0, 2000.0),
                   t.get_range("angle", [30.0, 90.0], 5.0, 180.0),
                   t.get_probability("s_bend", 0.5))

    def sample(self, rng: np.random.Generator) -> CurveLayout:
        return CurveLayout(self.radius.sample(rng), self.angle.sample(rng),
                           _flip(self.s_bend, rng), _flip(0.5, rng))


@dataclass(frozen=True)
class TJunctionLayout:
    """Attributes:
        skew: angle of the stem away from perpendicular, degrees.
    """

    skew: float


@dataclass(frozen=True)
class TJunctionConfig:
    """``[t_junction]``. Attributes:
        skew: range of the stem's angle away from perpendicular, degrees.
    """

    skew: Range = Range(-20.0, 20.0)

    @classmethod
    def read(cls, t: _Table) -> TJunctionConfig:
        return cls(t.get_range("skew", [-20.0, 20.0], -45.0, 45.0))

    def sample(self, rng: np.random.Generator) -> TJunctionLayout:
        return TJunctionLayout(self.skew.sample(rng))


@dataclass(frozen=True)
class CrossroadLayout:
    """Attributes:
        turn_lane: each approach gets an extra left-turn lane before the junction.
        turn_lane_length: length of that turn lane, m.
    """

    turn_lane: bool
    turn_lane_length: float


@dataclass(frozen=True)
class CrossroadConfig:
    """``[crossroad]``. Attributes:
        turn_lane: probability of an extra left-turn lane on every approach.
        turn_lane_length: range of the turn lane's length, m.
    """

    turn_lane: float = 1.0
    turn_lane_length: Range = Range(30.0, 60.0)

    @classmethod
    def read(cls, t: _Table) -> CrossroadConfig:
        return cls(t.get_probability("turn_lane", 1.0),
                   t.get_range("turn_lane_length", [30.0, 60.0], 10.0, 200.0))

    def sample(self, rng: np.random.Generator) -> CrossroadLayout:
        return CrossroadLayout(_flip(self.turn_lane, rng), self.turn_lane_length.sample(rng))


@dataclass(frozen=True)
class GridLayout:
    """Attributes:
        size: junctions per side.
        block: block edge length, m.
    """

    size: int
    block: float


@dataclass(frozen=True)
class GridConfig:
    """``[grid]``. Attributes:
        size: range of junctions per side (netgenerate ``--grid.number``).
        block: range of the block length, m (``--grid.length``).
    """

    size: Range = Range(2, 4, integer=True)
    block: Range = Range(80.0, 150.0)

    @classmethod
    def read(cls, t: _Table) -> GridConfig:
        return cls(t.get_range("size", [2, 4], 2, 8, integer=True),
                   t.get_range("block", [80.0, 150.0], 40.0, 500.0))

    def sample(self, rng: np.random.Generator) -> GridLayout:
        return GridLayout(self.size.sample(rng), self.block.sample(rng))


@dataclass(frozen=True)
class RandomLayout:
    """Attributes:
        iterations: netgenerate ``--rand.iterations``.
    """

    iterations: int


@dataclass(frozen=True)
class RandomConfig:
    """``[random]``. Attributes:
        iterations: range of netgenerate ``--rand.iterations`` (how many edges it tries to add).
    """

    iterations: Range = Range(20, 60, integer=True)

    @classmethod
    def read(cls, t: _Table) -> RandomConfig:
        return cls(t.get_range("iterations", [20, 60], 2, 1000, integer=True))

    def sample(self, rng: np.random.Generator) -> RandomLayout:
        return RandomLayout(self.iterations.sample(rng))


@dataclass(frozen=True)
class RoundaboutLayout:
    """Attributes:
        radius: ring radius (centre to the ring's reference line), m.
        arms: number of approach roads.
        ring_lanes: lanes on the ring.
    """

    radius: float
    arms: int
    ring_lanes: int


@dataclass(frozen=True)
class RoundaboutConfig:
    """``[roundabout]``. Attributes:
        radius: ring radius range, m.
        arms: range of the number of approach roads.
        ring_lanes: range of the lanes on the ring.
    """

    radius: Range = Range(15.0, 30.0)
    arms: Range = Range(3, 5, integer=True)
    ring_lanes: Range = Range(1, 2, integer=True)

    @classmethod
    def read(cls, t: _Table) -> RoundaboutConfig:
        return cls(t.get_range("radius", [15.0, 30.0], 10.0, 100.0),
                   t.get_range("arms", [3, 5], 3, 6, integer=True),
                   t.get_range("ring_lanes", [1, 2], 1, 3, integer=True))

    def sample(self, rng: np.random.Generator) -> RoundaboutLayout:
        return RoundaboutLayout(self.radius.sample(rng), self.arms.sample(rng), self.ring_lanes.sample(rng))


@dataclass(frozen=True)
class RampLayout:
    """An on-ramp (highway merge) or off-ramp (fork) next to the main road.

    Attributes:
        ramp_length: length of the ramp road, m.
        parallel_length: length of the acceleration / deceleration lane, m.
        angle: angle between ramp and main road where they meet, degrees.
    """

    ramp_length: float
    parallel_length: float
    angle: float


@dataclass(frozen=True)
class HighwayMergeConfig:
    """``[highway_merge]``. Attributes:
        ramp_length: range of the on-ramp length, m.
        parallel_length: range of the acceleration lane length, m.
        angle: range of the ramp's approach angle, degrees.
    """

    ramp_length: Range = Range(120.0, 200.0)
    parallel_length: Range = Range(80.0, 150.0)
    angle: Range = Range(8.0, 20.0)

    @classmethod
    def read(cls, t: _Table) -> HighwayMergeConfig:
        return cls(t.get_range("ramp_length", [120.0, 200.0], 50.0, 1000.0),
                   t.get_range("parallel_length", [80.0, 150.0], 20.0, 500.0),
                   t.get_range("angle", [8.0, 20.0], 3.0, 45.0))

    def sample(self, rng: np.random.Generator) -> RampLayout:
        return RampLayout(self.ramp_length.sample(rng), self.parallel_length.sample(rng),
                          self.angle.sample(rng))


@dataclass(frozen=True)
class ForkLayout:
    """Attributes:
        kind: ``off_ramp`` (a ramp leaves to the right) or ``split`` (the road splits in two).
        ramp: ramp geometry (``parallel_length`` is unused by ``split``).
    """

    kind: str
    ramp: RampLayout


@dataclass(frozen=True)
class ForkConfig:
    """``[fork]``. Attributes:
        kind: choice of ``off_ramp`` / ``split``.
        ramp_length: range of the branch length, m.
        parallel_length: range of the deceleration lane length (off-ramp), m.
        angle: range of the angle between the branches, degrees.
    """

    kind: Choice = Choice(FORK_KINDS, (1.0, 1.0))
    ramp_length: Range = Range(120.0, 200.0)
    parallel_length: Range = Range(60.0, 120.0)
    angle: Range = Range(10.0, 25.0)

    @classmethod
    def read(cls, t: _Table) -> ForkConfig:
        return cls(t.get_choice("kind", list(FORK_KINDS), FORK_KINDS),
                   t.get_range("ramp_length", [120.0, 200.0], 50.0, 1000.0),
                   t.get_range("parallel_length", [60.0, 120.0], 20.0, 500.0),
                   t.get_range("angle", [10.0, 25.0], 3.0, 60.0))

    def sample(self, rng: np.random.Generator) -> ForkLayout:
        kind = self.kind.sample(rng)
        return ForkLayout(kind, RampLayout(self.ramp_length.sample(rng), self.parallel_length.sample(rng),
                                           self.angle.sample(rng)))


Layout = (StraightLayout | CurveLayout | TJunctionLayout | CrossroadLayout | GridLayout | RandomLayout
          | RoundaboutLayout | RampLayout | ForkLayout)


# --------------------------------------------------------------------------- common sections


@dataclass(frozen=True)
class RoadConfig:
    """``[road]``: properties shared by every family.

    Attributes:
        lanes: lanes per direction.
        lane_width: lane width, m.
        speed: speed limit, m/s.
        junction: junction control (``traffic_light``, ``priority``, ``right_before_left``).
        crosswalks: probability of sidewalks and pedestrian crossings at junctions.
        grade: road grade (rise over run) of the tilted ground plane; 0 is flat.
        length: length of each approach / road segment, m.
    """

    lanes: Range = Range(1, 3, integer=True)
    lane_width: Range = Range(3.0, 3.75)
    speed: Range = Range(11.0, 16.7)
    junction: Choice = Choice(JUNCTION_TYPES, (1.0, 1.0, 1.0))
    crosswalks: float = 0.5
    grade: Range = Range(0.0, 0.0)
    length: Range = Range(120.0, 200.0)

    @classmethod
    def read(cls, t: _Table) -> RoadConfig:
        return cls(t.get_range("lanes", [1, 3], 1, 6, integer=True),
                   t.get_range("lane_width", [3.0, 3.75], 2.5, 5.0),
                   t.get_range("speed", [11.0, 16.7], 3.0, 45.0),
                   t.get_choice("junction", list(JUNCTION_TYPES), JUNCTION_TYPES),
                   t.get_probability("crosswalks", 0.5),
                   t.get_range("grade", 0.0, -0.1, 0.1),
                   t.get_range("length", [120.0, 200.0], 80.0, 2000.0))


@dataclass(frozen=True)
class TrafficConfig:
    """``[traffic]``: consumed by :mod:`simdata.drive`.

    Attributes:
        vehicles: range of background vehicles.
        ego_speed_factor: range of the ego's speed factor (1 = the speed limit).
        tls_cycle: range of the traffic-light cycle time, s.
        ego_start: range of where the ego starts, metres before the first junction or feature
            (roundabout entry, merge, fork) on its route (without one: before the end of its
            first edge); the ego always keeps ``simdata.drive.ROAD_BEHIND_M`` of road behind it.
    """

    vehicles: Range = Range(10, 40, integer=True)
    ego_speed_factor: Range = Range(0.8, 1.0)
    tls_cycle: Range = Range(60.0, 90.0)
    ego_start: Range = Range(*EGO_START_M)

    @classmethod
    def read(cls, t: _Table) -> TrafficConfig:
        return cls(t.get_range("vehicles", [10, 40], 0, 1000, integer=True),
                   t.get_range("ego_speed_factor", [0.8, 1.0], 0.1, 2.0),
                   t.get_range("tls_cycle", [60.0, 90.0], 10.0, 300.0),
                   t.get_range("ego_start", list(EGO_START_M), 0.0, 1000.0))


@dataclass(frozen=True)
class FramesConfig:
    """``[frames]``. Attributes:
        hz: sampling rate, Hz (OpenLane-V2 uses 2.0).
        count: frames per segment.
    """

    hz: float = 2.0
    count: int = 20

    @classmethod
    def read(cls, t: _Table) -> FramesConfig:
        hz = t.get_number("hz", 2.0, 0.1, 10.0)
        steps = 1.0 / (hz * SIM_STEP_S)
        if abs(steps - round(steps)) > 1e-9:
            raise t.fail(t.key("hz"), f"a rate whose period is a whole number of {SIM_STEP_S} s simulation "
                                      "steps (10, 5, 2.5, 2, 1, 0.5, ...)", hz)
        return cls(hz, t.get_number("count", 20, 1, 1000, integer=True))


@dataclass(frozen=True)
class RigConfig:
    """``[rig]``. Attributes:
        image_size: (width, height) of each camera image, pixels (the shipped presets use
            640 x 360; ``hd.toml`` 1600 x 900). The code default stays the nuScenes 1600 x 900.
        cameras: camera rig name: ``"nuscenes"`` (subset_B's six cameras) or ``"av2"`` (subset_A's
            seven Argoverse 2 ring cameras, scaled by ``image_size[0] / 1600``; ``Rig.named``).
            ``simdata generate --subset subset_A|subset_B`` picks the subset's rig over this; without
            ``--subset`` the subset is this rig's (``simdata.rig.RIG_SUBSETS``).
        pose_jitter_deg: per-camera pose-angle std, degrees (``Rig.jittered``; 0 = none).
        pose_jitter_m: per-camera lever-arm std, metres.
        intrinsics_jitter: per-segment relative focal-length std.
        calibration_yaw_deg / calibration_pitch_deg / calibration_lever_arm_m: extrinsic error of
            the *written* calibration only (``Rig.miscalibrated``): every camera's yaw and pitch are
            written off by exactly this many degrees (seeded signs), its lever arm by this many
            metres (a seeded horizontal direction); the render and the ground truth keep the true
            rig, as a miscalibrated real rig would. 0 (the default) writes the true calibration.
    """

    image_size: tuple[int, int] = (1600, 900)
    cameras: str = "nuscenes"
    pose_jitter_deg: float = 0.0
    pose_jitter_m: float = 0.0
    intrinsics_jitter: float = 0.0
    calibration_yaw_deg: float = 0.0
    calibration_pitch_deg: float = 0.0
    calibration_lever_arm_m: float = 0.0

    @classmethod
    def read(cls, t: _Table) -> RigConfig:
        size = t._raw("image_size", [1600, 900])
        if (not isinstance(size, list) or len(size) != 2
                or not all(isinstance(v, int) and not isinstance(v, bool) and 16 <= v <= 8192 for v in size)):
            raise t.fail(t.key("image_size"), "[width, height], integers in [16, 8192]", size)
        return cls((size[0], size[1]), t.get_str("cameras", "nuscenes", CAMERA_RIGS),
                   float(t.get_number("pose_jitter_deg", 0.0, 0.0, 5.0)),
                   float(t.get_number("pose_jitter_m", 0.0, 0.0, 0.5)),
                   float(t.get_number("intrinsics_jitter", 0.0, 0.0, 0.2)),
                   float(t.get_number("calibration_yaw_deg", 0.0, 0.0, 10.0)),
                   float(t.get_number("calibration_pitch_deg", 0.0, 0.0, 10.0)),
                   float(t.get_number("calibration_lever_arm_m", 0.0, 0.0, 1.0)))

    def make_rig(self, rng: np.random.Generator | None = None, scale: float = 1.0, cameras: str | None = None):
        """The rig ``cameras`` (default: ``self.cameras``) at ``image_size * scale`` (see ``Rig.named``,
        ``Rig.scaled``), jittered with ``rng`` when given."""
        from simdata.rig import Rig

        rig = Rig.named(cameras or self.cameras, self.image_size).scaled(scale)
        if rng is not None:
            rig = rig.jittered(rng, rotation_deg=self.pose_jitter_deg, translation_m=self.pose_jitter_m,
                               focal_frac=self.intrinsics_jitter)
        return rig

    def written_rig(self, rig, rng: np.random.Generator):
        """The rig whose calibration is written: ``rig`` itself, or ``rig.miscalibrated`` by the
        ``calibration_*`` errors (drawn from ``rng``)."""
        return rig.miscalibrated(rng, yaw_deg=self.calibration_yaw_deg, pitch_deg=self.calibration_pitch_deg,
                                 lever_arm_m=self.calibration_lever_arm_m)


@dataclass(frozen=True)
class RenderConfig:
    """``[render]``: validated here, consumed by the renderer.

    Attributes:
        enabled: render camera images (on unless a preset turns it off; ``simdata generate
            --no-render`` turns it off for a run).
        spp: samples per pixel.
        resolution_scale: image size factor relative to ``rig.image_size``.
        max_depth: path-tracer bounce depth.
    """

    enabled: bool = True
    spp: int = 16
    resolution_scale: float = 1.0
    max_depth: int = 2

    @classmethod
    def read(cls, t: _Table) -> RenderConfig:
        return cls(t.get_bool("enabled", True), t.get_number("spp", 16, 1, 4096, integer=True),
                   t.get_number("resolution_scale", 1.0, 0.05, 1.0),
                   t.get_number("max_depth", 2, 1, 64, integer=True))


LANE_INSTANCE_RULES = ("merged", "sumo")  # simdata.roadmap.instances.LANE_INSTANCE_RULES


@dataclass(frozen=True)
class AnnotationConfig:
    """``[annotation]``: how the ground truth is drawn; consumed by ``simdata.roadmap.extract_roadmap``.

    Attributes:
        lane_instances: ``"merged"``: a chain of 1-to-1 continuations (no fork, merge or
            intersection border between its lanes) is one lane instance, as OpenLane-V2 draws them
            (docs/roadmap.md, "Lane instances"); ``"sumo"``: one instance per SUMO lane, normal or
            junction-internal (a cut at every node of the network).
    """

    lane_instances: str = "merged"

    @classmethod
    def read(cls, t: _Table) -> AnnotationConfig:
        return cls(t.get_str("lane_instances", "merged", LANE_INSTANCE_RULES))


LOOKS_DIR = SCENES_DIR / "looks"  # named looks: scenes/looks/<name>.toml, an [appearance] table each
VEHICLE_PALETTES = ("realistic", "vivid")  # simdata.appearance.PALETTES
VEHICLE_CLASSES = ("car", "suv", "van", "truck", "bus")  # simdata.render.vehicles.VEHICLE_SIZES


def look_names() -> tuple[str, ...]:
    """``plain`` and the named looks in ``scenes/looks/``."""
    return ("plain",) + tuple(sorted(p.stem for p in LOOKS_DIR.glob("*.toml")))


def load_look(name: str) -> AppearanceConfig:
    """The ``[appearance]`` of a preset that says only ``look = name`` (``plain`` or a look file)."""
    table = _Table({"look": name}, "appearance", "look")
    out = AppearanceConfig.read(table)
    table.done()
    return out


@dataclass(frozen=True)
class AppearanceConfig:
    """``[appearance]``: how a segment looks; sampled per segment by ``simdata.appearance.sample_look``.

    ``look = "plain"`` (the default) is the original seeded look (flat asphalt, box vehicles, a
    clean pinhole camera); every other key is then unused. Any other name loads
    ``scenes/looks/<name>.toml`` (an ``[appearance]`` table) as the defaults of the keys below, which
    the preset may override. Ranges are ``[min, max]`` (or a fixed number), sampled per segment
    (the camera effects per camera and segment) from the segment seed.

    Attributes:
        look: ``plain`` or a look name.
        hour: the time of day, hours (local solar time); the sun's elevation and azimuth follow
            (dusk from ~18 h).
        sun_heading: degrees: the compass direction of world +x (turns the sun azimuth).
        overcast: probability of an overcast sky (dim diffuse light, no sun, no hard shadows).
        wet: probability of a wet road (glossy, darker asphalt).
        haze: extinction coefficient (1/m) of a depth-based haze added in post.
        asphalt_tone: asphalt reflectance (grey).
        asphalt_texture: strength (0..1) of the procedural asphalt (noise, patches, cracks, tyre wear).
        paint_wear: 0 (fresh) .. 1 (gone): how much of the paint is worn / faded.
        dash_missing: fraction of dashes almost entirely worn away (still dashed dividers in the GT).
        vehicle_palette: car paints, ``realistic`` (mostly whites, greys, blacks) or ``vivid``.
        vehicle_classes: the body-shape mix (car, suv, van, truck, bus).
        parked_cars: probability that a kerb-side slot holds a parked car (not on motorways).
        exposure: EV stops per camera.
        white_balance: per-camera red / blue gain jitter (relative).
        vignetting: corner darkening (0..1) per camera.
        noise: sensor noise sigma in 8-bit levels per camera.
        jpeg_quality: JPEG quality per camera.
    """

    look: str = "plain"
    hour: Range = Range(9.0, 16.0)
    sun_heading: Range = Range(0.0, 360.0)
    overcast: float = 0.0
    wet: float = 0.0
    haze: Range = Range(0.0, 0.0)
    asphalt_tone: Range = Range(0.05, 0.11)
    asphalt_texture: Range = Range(0.0, 0.0)
    paint_wear: Range = Range(0.0, 0.0)
    dash_missing: Range = Range(0.0, 0.0)
    vehicle_palette: Choice = Choice(("realistic",), (1.0,))
    vehicle_classes: Choice = Choice(("car",), (1.0,))
    parked_cars: Range = Range(0.0, 0.0)
    exposure: Range = Range(0.0, 0.0)
    white_balance: Range = Range(0.0, 0.0)
    vignetting: Range = Range(0.0, 0.0)
    noise: Range = Range(0.0, 0.0)
    jpeg_quality: Range = Range(90, 90, integer=True)

    @property
    def plain(self) -> bool:
        """True for the original look."""
        return self.look == "plain"

    @classmethod
    def read(cls, t: _Table) -> AppearanceConfig:
        look = t.get_str("look", "plain", look_names())
        if look == "plain":
            extra = [k for k in t.data if k != "look"]
            if extra:
                raise ConfigError(f"{t.source}: {t.key(extra[0])}: only used with a named look "
                                  f"(appearance.look = one of {', '.join(look_names()[1:])}), got look = \"plain\"")
            return cls()
        path = LOOKS_DIR / f"{look}.toml"
        source = _display(path)
        try:
            data = tomllib.loads(path.read_text(encoding="utf-8"))
        except tomllib.TOMLDecodeError as exc:
            raise ConfigError(f"{source}: TOML syntax error: {exc}") from None
        base = _Table(data, "", source).sub("appearance")
        if "look" in base.data:
            raise ConfigError(f"{source}: appearance.look: not allowed in a look file")
        base.seen.add("look")
        cls._read_values(base, {})  # the look file itself must be valid
        base.done()
        return cls(look, **cls._read_values(t, base.data))

    @staticmethod
    def _read_values(t: _Table, d: dict) -> dict:
        """The keys other than ``look`` (``d``: the raw defaults of a look file)."""
        def rng(name, default, lo, hi, integer=False):
            return t.get_range(name, d.get(name, default), lo, hi, integer)

        return {
            "hour": rng("hour", [9.0, 16.0], 5.0, 20.0),
            "sun_heading": rng("sun_heading", [0.0, 360.0], 0.0, 360.0),
            "overcast": t.get_probability("overcast", d.get("overcast", 0.0)),
            "wet": t.get_probability("wet", d.get("wet", 0.0)),
            "haze": rng("haze", 0.0, 0.0, 0.05),
            "asphalt_tone": rng("asphalt_tone", [0.05, 0.11], 0.02, 0.3),
            "asphalt_texture": rng("asphalt_texture", 0.0, 0.0, 1.0),
            "paint_wear": rng("paint_wear", 0.0, 0.0, 1.0),
            "dash_missing": rng("dash_missing", 0.0, 0.0, 1.0),
            "vehicle_palette": t.get_choice("vehicle_palette", d.get("vehicle_palette", "realistic"),
                                            VEHICLE_PALETTES),
            "vehicle_classes": t.get_choice("vehicle_classes", d.get("vehicle_classes", "car"), VEHICLE_CLASSES),
            "parked_cars": rng("parked_cars", 0.0, 0.0, 1.0),
            "exposure": rng("exposure", 0.0, -3.0, 3.0),
            "white_balance": rng("white_balance", 0.0, -0.5, 0.5),
            "vignetting": rng("vignetting", 0.0, 0.0, 1.0),
            "noise": rng("noise", 0.0, 0.0, 30.0),
            "jpeg_quality": rng("jpeg_quality", 90, 10, 100, integer=True),
        }


# --------------------------------------------------------------------------- the scene


@dataclass(frozen=True)
class LayoutConfigs:
    """The family tables; every one has defaults so a mixture can sample any family.

    Attributes:
        straight, curve, t_junction, crossroad, grid, random, roundabout, highway_merge, fork:
            the ``[<family>]`` table of the same name.
    """

    straight: StraightConfig = field(default_factory=StraightConfig)
    curve: CurveConfig = field(default_factory=CurveConfig)
    t_junction: TJunctionConfig = field(default_factory=TJunctionConfig)
    crossroad: CrossroadConfig = field(default_factory=CrossroadConfig)
    grid: GridConfig = field(default_factory=GridConfig)
    random: RandomConfig = field(default_factory=RandomConfig)
    roundabout: RoundaboutConfig = field(default_factory=RoundaboutConfig)
    highway_merge: HighwayMergeConfig = field(default_factory=HighwayMergeConfig)
    fork: ForkConfig = field(default_factory=ForkConfig)


_LAYOUT_READERS = {
    "straight": StraightConfig, "curve": CurveConfig, "t_junction": TJunctionConfig,
    "crossroad": CrossroadConfig, "grid": GridConfig, "random": RandomConfig,
    "roundabout": RoundaboutConfig, "highway_merge": HighwayMergeConfig, "fork": ForkConfig,
}


@dataclass(frozen=True)
class SceneConfig:
    """One loaded preset.

    Attributes:
        name: preset name (``[scene] name``).
        family: a family name or ``mixture``.
        families: the families to sample from with their weights (one entry unless a mixture).
        road: ``[road]``.
        layouts: the family tables.
        traffic: ``[traffic]``.
        frames: ``[frames]``.
        rig: ``[rig]``.
        render: ``[render]``.
        source: the file it came from.
        annotation: ``[annotation]``.
        appearance: ``[appearance]``.
    """

    name: str
    family: str
    families: Choice
    road: RoadConfig
    layouts: LayoutConfigs
    traffic: TrafficConfig
    frames: FramesConfig
    rig: RigConfig
    render: RenderConfig
    source: str = ""
    annotation: AnnotationConfig = field(default_factory=AnnotationConfig)
    appearance: AppearanceConfig = field(default_factory=AppearanceConfig)


def _resolve(path_or_name: str | Path) -> Path:
    text = str(path_or_name)
    if isinstance(path_or_name, Path) or "/" in text or text.endswith(".toml"):
        return Path(path_or_name)
    return SCENES_DIR / f"{text}.toml"


def _display(path: Path) -> str:
    try:
        return str(path.resolve().relative_to(SCENES_DIR.parent))
    except ValueError:
        return str(path)


def load_scene(path_or_name: str | Path) -> SceneConfig:
    """Load and validate a preset: a path to a ``.toml`` file or a bare name in ``scenes/``.

    Raises:
        ConfigError: missing file, TOML syntax error, or any value off the schema.
    """
    path = _resolve(path_or_name)
    source = _display(path)
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        known = ", ".join(sorted(p.stem for p in SCENES_DIR.glob("*.toml")))
        raise ConfigError(f"{source}: no such scene file (presets: {known})") from None
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{source}: TOML syntax error: {exc}") from None
    return _read_scene(_Table(data, "", source))


def _read_scene(root: _Table) -> SceneConfig:
    scene = root.sub("scene")
    name = scene.get_str("name", Path(root.source).stem)
    family = scene.get_str("family", "mixture", FAMILIES + ("mixture",))
    scene.done()
    if family == "mixture":
        families = root.get_choice("mixture", {f: 1.0 for f in FAMILIES}, FAMILIES)
    elif "mixture" in root.data:
        raise ConfigError(f"{root.source}: mixture: only allowed with scene.family = \"mixture\", "
                          f"got scene.family = \"{family}\"")
    else:
        families = Choice((family,), (1.0,))
    sections = {"road": RoadConfig, "traffic": TrafficConfig, "frames": FramesConfig,
                "rig": RigConfig, "render": RenderConfig, "annotation": AnnotationConfig,
                "appearance": AppearanceConfig, **_LAYOUT_READERS}
    parsed = {}
    for key, cls in sections.items():
        table = root.sub(key)
        parsed[key] = cls.read(table)
        table.done()
    root.done()
    layouts = LayoutConfigs(**{k: parsed[k] for k in _LAYOUT_READERS})
    return SceneConfig(name, family, families, parsed["road"], layouts, parsed["traffic"],
                       parsed["frames"], parsed["rig"], parsed["render"], root.source,
                       annotation=parsed["annotation"], appearance=parsed["appearance"])


# --------------------------------------------------------------------------- sampling


@dataclass(frozen=True)
class RoadParams:
    """Concrete ``[road]`` values for one segment (see :class:`RoadConfig`).

    Attributes:
        lanes, lane_width, speed, junction, crosswalks, grade, length: resolved values.
    """

    lanes: int
    lane_width: float
    speed: float
    junction: str
    crosswalks: bool
    grade: float
    length: float


@dataclass(frozen=True)
class TrafficParams:
    """Concrete ``[traffic]`` values for one segment (see :class:`TrafficConfig`).

    Attributes:
        vehicles, ego_speed_factor, tls_cycle, ego_start: resolved values.
    """

    vehicles: int
    ego_speed_factor: float
    tls_cycle: float
    ego_start: float


@dataclass(frozen=True)
class SegmentParams:
    """Everything needed to build and drive one segment; no ranges left.

    Attributes:
        scene: preset name.
        family: the road family of this segment.
        seed: SUMO seed (``--seed``) for the network and the simulation.
        road: road values.
        layout: the family's own values (``StraightLayout`` for ``straight``, ...).
        traffic: traffic values.

    The frame rate and count are not sampled: they are the preset's ``frames`` table (or the
    run's ``--frames``).
    """

    scene: str
    family: str
    seed: int
    road: RoadParams
    layout: Layout
    traffic: TrafficParams

    def to_dict(self) -> dict[str, Any]:
        """JSON-friendly nested dict (for the manifest)."""
        return asdict(self)


def sample_segment(cfg: SceneConfig, rng: np.random.Generator) -> SegmentParams:
    """Resolve every range and choice of ``cfg`` into one segment; deterministic in ``rng``'s state."""
    family = cfg.families.sample(rng)
    r = cfg.road
    road = RoadParams(r.lanes.sample(rng), round(r.lane_width.sample(rng), 3), round(r.speed.sample(rng), 3),
                      r.junction.sample(rng), _flip(r.crosswalks, rng), round(r.grade.sample(rng), 5),
                      round(r.length.sample(rng), 2))
    layout = getattr(cfg.layouts, family).sample(rng)
    t = cfg.traffic
    vehicles, speed_factor, tls_cycle = t.vehicles.sample(rng), t.ego_speed_factor.sample(rng), t.tls_cycle.sample(rng)
    seed = int(rng.integers(0, 2**31 - 1))
    # drawn after the network seed: the networks of a preset do not depend on where the ego starts
    traffic = TrafficParams(vehicles, speed_factor, tls_cycle, round(t.ego_start.sample(rng), 2))
    return SegmentParams(cfg.name, family, seed, road, layout, traffic)

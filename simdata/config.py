"""Scene presets: the TOML schema, its validation, and per-segment sampling.

A preset (``scenes/<name>.toml``) describes a *distribution* of road scenes. Values are
either fixed (``lanes = 2``) or inclusive ranges (``lanes = [1, 3]``); categorical values
are a string, a list of strings (uniform) or a ``{name = weight}`` table. Each table is a frozen
dataclass whose fields carry the defaults and, in their annotations, the allowed values
(``Annotated[Range, RangeOf(15.0, 2000.0)]``); `simdata.tomlconfig.build` reads the file into
them and checks every key. ``load_scene(preset, {"road.lanes": 2})`` (``simdata generate --set``)
overrides keys before they are read. :func:`sample_segment` resolves one concrete
:class:`SegmentParams` per segment from a seeded ``numpy.random.Generator``.

Errors are :class:`ConfigError` (`simdata.tomlconfig`'s, the error of every config file of the
project) and name the file, the key path and what was expected::

    scenes/bad.toml: road.lane_width: expected a number or [min, max] in [2.5, 5.0], got "wide"
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field, fields
from pathlib import Path
from typing import Annotated, Any

import numpy as np

from simdata.semantics import semantic_classes
from simdata.tomlconfig import (
    ConfigError,
    Number,
    OneOf,
    Probability,
    build,
    build_fields,
    check_keys,
    check_table,
    fail,
    is_integer,
    is_number,
    override,
    read_toml,
    subkey,
)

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


# --------------------------------------------------------------------------- value specs
# ``Annotated[Range, RangeOf(lo, hi)]`` and the like: how `simdata.tomlconfig.build` reads a field.


@dataclass(frozen=True)
class RangeOf:
    """A `Range` field: a number (``integer``: an integer) or ``[min, max]``, within ``[lo, hi]``."""

    lo: float
    hi: float
    integer: bool = False

    def _bounds(self) -> str:
        return f"[{int(self.lo)}, {int(self.hi)}]" if self.integer else f"[{float(self.lo)!r}, {float(self.hi)!r}]"

    def describe(self) -> str:
        return f"{'an integer' if self.integer else 'a number'} or [min, max] in {self._bounds()}"

    def read(self, value: Any, key: str, source: str) -> Range:
        pair = value if isinstance(value, list) else [value, value]
        if len(pair) != 2:
            raise fail(source, key, self.describe(), value)
        for i, v in enumerate(pair):
            ok = is_integer(v) if self.integer else is_number(v)
            if not ok or not self.lo <= v <= self.hi:
                raise fail(source, key + (f"[{i}]" if isinstance(value, list) else ""), self.describe(), v)
        if pair[0] > pair[1]:
            raise fail(source, key, f"[min, max] with min <= max in {self._bounds()}", value)
        return Range(pair[0], pair[1], self.integer)


@dataclass(frozen=True)
class ChoiceOf:
    """A `Choice` field: a name, a list of names (uniform) or a ``{name = weight}`` table."""

    allowed: tuple[str, ...]

    def describe(self) -> str:
        return f"one of {', '.join(self.allowed)} (a name, a list of names or a {{name = weight}} table)"

    def read(self, value: Any, key: str, source: str) -> Choice:
        if isinstance(value, str):
            value = [value]
        if isinstance(value, list):
            value = {v: 1.0 for v in value} if all(isinstance(v, str) for v in value) else value
        if not isinstance(value, dict) or not value:
            raise fail(source, key, self.describe(), value)
        for option, weight in value.items():
            if option not in self.allowed:
                raise fail(source, key, self.describe(), option)
            if not is_number(weight) or weight < 0:
                raise fail(source, f"{key}.{option}", "a weight >= 0", weight)
        if sum(value.values()) <= 0:
            raise fail(source, key, "weights with a positive sum", value)
        return Choice(tuple(value), tuple(float(w) for w in value.values()))


@dataclass(frozen=True)
class StepRate(Number):
    """A frame rate in ``[lo, hi]`` Hz whose period is a whole number of simulation steps."""

    def read(self, value: Any, key: str, source: str) -> float:
        hz = super().read(value, key, source)
        steps = 1.0 / (hz * SIM_STEP_S)
        if abs(steps - round(steps)) > 1e-9:
            raise fail(source, key, f"a rate whose period is a whole number of {SIM_STEP_S} s simulation "
                                    "steps (10, 5, 2.5, 2, 1, 0.5, ...)", hz)
        return hz


@dataclass(frozen=True)
class ImageSize:
    """``[width, height]``, integers in ``[lo, hi]``; read as a tuple."""

    lo: int
    hi: int

    def read(self, value: Any, key: str, source: str) -> tuple[int, int]:
        if (not isinstance(value, list) or len(value) != 2
                or not all(is_integer(v) and self.lo <= v <= self.hi for v in value)):
            raise fail(source, key, f"[width, height], integers in [{self.lo}, {self.hi}]", value)
        return (value[0], value[1])


def _range(lo: float, hi: float, integer: bool = False):
    return Annotated[Range, RangeOf(lo, hi, integer)]


def _number(lo: float, hi: float, integer: bool = False):
    return Annotated[int if integer else float, Number(lo, hi, integer)]


Prob = Annotated[float, Probability()]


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

    lane_drop: Prob = 0.5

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

    radius: _range(15.0, 2000.0) = Range(40.0, 200.0)
    angle: _range(5.0, 180.0) = Range(30.0, 90.0)
    s_bend: Prob = 0.5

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

    skew: _range(-45.0, 45.0) = Range(-20.0, 20.0)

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

    turn_lane: Prob = 1.0
    turn_lane_length: _range(10.0, 200.0) = Range(30.0, 60.0)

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

    size: _range(2, 8, integer=True) = Range(2, 4, integer=True)
    block: _range(40.0, 500.0) = Range(80.0, 150.0)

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

    iterations: _range(2, 1000, integer=True) = Range(20, 60, integer=True)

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

    radius: _range(10.0, 100.0) = Range(15.0, 30.0)
    arms: _range(3, 6, integer=True) = Range(3, 5, integer=True)
    ring_lanes: _range(1, 3, integer=True) = Range(1, 2, integer=True)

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

    ramp_length: _range(50.0, 1000.0) = Range(120.0, 200.0)
    parallel_length: _range(20.0, 500.0) = Range(80.0, 150.0)
    angle: _range(3.0, 45.0) = Range(8.0, 20.0)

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

    kind: Annotated[Choice, ChoiceOf(FORK_KINDS)] = Choice(FORK_KINDS, (1.0, 1.0))
    ramp_length: _range(50.0, 1000.0) = Range(120.0, 200.0)
    parallel_length: _range(20.0, 500.0) = Range(60.0, 120.0)
    angle: _range(3.0, 60.0) = Range(10.0, 25.0)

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

    lanes: _range(1, 6, integer=True) = Range(1, 3, integer=True)
    lane_width: _range(2.5, 5.0) = Range(3.0, 3.75)
    speed: _range(3.0, 45.0) = Range(11.0, 16.7)
    junction: Annotated[Choice, ChoiceOf(JUNCTION_TYPES)] = Choice(JUNCTION_TYPES, (1.0, 1.0, 1.0))
    crosswalks: Prob = 0.5
    grade: _range(-0.1, 0.1) = Range(0.0, 0.0)
    length: _range(80.0, 2000.0) = Range(120.0, 200.0)


@dataclass(frozen=True)
class TrafficConfig:
    """``[traffic]``: consumed by :mod:`simdata.drive`.

    Attributes:
        vehicles: range of background vehicles.
        ego_speed_factor: range of the ego's speed factor (1 = the speed limit).
        tls_cycle: range of the traffic-light cycle time, s.
        ego_start: range of where the ego starts, metres before the first junction or feature
            (roundabout entry, merge, fork) on its route (without one: before the end of its
            first edge); negative: that far past it, so that a one-frame segment can show the
            junction behind the ego as later frames of a drive do. The ego always keeps
            ``simdata.drive.ROAD_BEHIND_M`` of road behind it.
    """

    vehicles: _range(0, 1000, integer=True) = Range(10, 40, integer=True)
    ego_speed_factor: _range(0.1, 2.0) = Range(0.8, 1.0)
    tls_cycle: _range(10.0, 300.0) = Range(60.0, 90.0)
    ego_start: _range(-1000.0, 1000.0) = Range(*EGO_START_M)


@dataclass(frozen=True)
class FramesConfig:
    """``[frames]``. Attributes:
        hz: sampling rate, Hz (OpenLane-V2 uses 2.0).
        count: frames per segment.
    """

    hz: Annotated[float, StepRate(0.1, 10.0)] = 2.0
    count: _number(1, 1000, integer=True) = 20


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

    image_size: Annotated[tuple[int, int], ImageSize(16, 8192)] = (1600, 900)
    cameras: Annotated[str, OneOf(CAMERA_RIGS)] = "nuscenes"
    pose_jitter_deg: _number(0.0, 5.0) = 0.0
    pose_jitter_m: _number(0.0, 0.5) = 0.0
    intrinsics_jitter: _number(0.0, 0.2) = 0.0
    calibration_yaw_deg: _number(0.0, 10.0) = 0.0
    calibration_pitch_deg: _number(0.0, 10.0) = 0.0
    calibration_lever_arm_m: _number(0.0, 1.0) = 0.0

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


#: semantic class names (``simdata.semantics``), the values ``[render] label_thin_classes`` may hold
SEMANTIC_NAMES = tuple(semantic_classes())
#: the render keys of the coverage-aware labels; left out of the records while ``label_supersample = 1``
LABEL_KEYS = ("label_supersample", "label_coverage", "label_thin_classes")


@dataclass(frozen=True)
class RenderConfig:
    """``[render]``: validated here, consumed by the renderer.

    Attributes:
        enabled: render camera images (on unless a preset turns it off; ``simdata generate
            --no-render`` turns it off for a run).
        spp: samples per pixel.
        resolution_scale: image size factor relative to ``rig.image_size``.
        max_depth: path-tracer bounce depth.
        label_supersample: ``k``: the semantic pass also casts ``k x k`` sub-pixel rays per pixel
            and a thin class wins a pixel it covers enough of (coverage-aware labels); 1 (the
            default) = exact pixel-centre labels. RGB and depth are the same either way.
        label_coverage: the fraction of a pixel's ``k x k`` sub-samples a thin class needs to win
            it (a pixel whose centre already hits a thin class keeps it).
        label_thin_classes: the semantic class names that may win a pixel by coverage, in
            tie-break order (names of ``simdata.semantics.SemanticClass``, lower case).
    """

    enabled: bool = True
    spp: _number(1, 4096, integer=True) = 16
    resolution_scale: _number(0.05, 1.0) = 1.0
    max_depth: _number(1, 64, integer=True) = 2
    label_supersample: _number(1, 8, integer=True) = 1
    label_coverage: _number(0.01, 1.0) = 0.25
    label_thin_classes: tuple[Annotated[str, OneOf(SEMANTIC_NAMES)], ...] = (
        "lane_divider_dashed", "lane_divider_solid", "ped_crossing", "stop_line")

    def record(self) -> dict:
        """The table as the manifest and the segment records store it: the label keys only when
        ``label_supersample > 1`` (so exact-label datasets keep the records they had)."""
        out = asdict(self)
        if self.label_supersample == 1:
            for k in LABEL_KEYS:
                out.pop(k)
        return out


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

    lane_instances: Annotated[str, OneOf(LANE_INSTANCE_RULES)] = "merged"


LOOKS_DIR = SCENES_DIR / "looks"  # named looks: scenes/looks/<name>.toml, an [appearance] table each
VEHICLE_PALETTES = ("realistic", "vivid")  # simdata.appearance.PALETTES
VEHICLE_CLASSES = ("car", "suv", "van", "truck", "bus")  # simdata.render.vehicles.VEHICLE_SIZES


def look_names() -> tuple[str, ...]:
    """``plain`` and the named looks in ``scenes/looks/``."""
    return ("plain",) + tuple(sorted(p.stem for p in LOOKS_DIR.glob("*.toml")))


def load_look(name: str) -> AppearanceConfig:
    """The ``[appearance]`` of a preset that says only ``look = name`` (``plain`` or a look file)."""
    return build(AppearanceConfig, {"look": name}, "appearance", "look")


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

    look: Annotated[str, OneOf(look_names)] = "plain"
    hour: _range(5.0, 20.0) = Range(9.0, 16.0)
    sun_heading: _range(0.0, 360.0) = Range(0.0, 360.0)
    overcast: Prob = 0.0
    wet: Prob = 0.0
    haze: _range(0.0, 0.05) = Range(0.0, 0.0)
    asphalt_tone: _range(0.02, 0.3) = Range(0.05, 0.11)
    asphalt_texture: _range(0.0, 1.0) = Range(0.0, 0.0)
    paint_wear: _range(0.0, 1.0) = Range(0.0, 0.0)
    dash_missing: _range(0.0, 1.0) = Range(0.0, 0.0)
    vehicle_palette: Annotated[Choice, ChoiceOf(VEHICLE_PALETTES)] = Choice(("realistic",), (1.0,))
    vehicle_classes: Annotated[Choice, ChoiceOf(VEHICLE_CLASSES)] = Choice(("car",), (1.0,))
    parked_cars: _range(0.0, 1.0) = Range(0.0, 0.0)
    exposure: _range(-3.0, 3.0) = Range(0.0, 0.0)
    white_balance: _range(-0.5, 0.5) = Range(0.0, 0.0)
    vignetting: _range(0.0, 1.0) = Range(0.0, 0.0)
    noise: _range(0.0, 30.0) = Range(0.0, 0.0)
    jpeg_quality: _range(10, 100, integer=True) = Range(90, 90, integer=True)

    @property
    def plain(self) -> bool:
        """True for the original look."""
        return self.look == "plain"

    @classmethod
    def from_toml(cls, table: dict, where: str, source: str) -> AppearanceConfig:
        """The ``[appearance]`` table: a named look's file gives the defaults the table overrides."""
        look = OneOf(look_names).read(table.get("look", "plain"), subkey(where, "look"), source)
        if look == "plain":
            extra = [k for k in table if k != "look"]
            if extra:
                raise ConfigError(f"{source}: {subkey(where, extra[0])}: only used with a named look "
                                  f"(appearance.look = one of {', '.join(look_names()[1:])}), got look = \"plain\"")
            return cls()
        path = LOOKS_DIR / f"{look}.toml"
        look_source = _display(path)
        base = check_table(read_toml(path, look_source).get("appearance", {}), "appearance", look_source)
        if "look" in base:
            raise ConfigError(f"{look_source}: appearance.look: not allowed in a look file")
        build_fields(cls, base, "appearance", look_source)  # the look file itself must be valid
        return build_fields(cls, {**base, **table, "look": look}, where, source)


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


@dataclass(frozen=True)
class SceneTable:
    """``[scene]``. Attributes:
        name: preset name (default: the file's stem).
        family: a family name or ``mixture``.
    """

    name: str = ""
    family: Annotated[str, OneOf(FAMILIES + ("mixture",))] = "mixture"


@dataclass(frozen=True)
class SceneFile:
    """The tables of a preset file as written; `load_scene` makes the `SceneConfig` of it.

    Attributes:
        scene: ``[scene]``.
        mixture: ``[mixture]``: the family weights of a mixture (default: every family, weight 1).
        road, traffic, frames, rig, render, annotation, appearance: the sections of `SceneConfig`.

    The family tables (``[straight]``, ``[curve]``, ...) stand beside them and are read into `LayoutConfigs`.
    """

    scene: SceneTable = field(default_factory=SceneTable)
    mixture: Annotated[Choice, ChoiceOf(FAMILIES)] = Choice(FAMILIES, (1.0,) * len(FAMILIES))
    road: RoadConfig = field(default_factory=RoadConfig)
    traffic: TrafficConfig = field(default_factory=TrafficConfig)
    frames: FramesConfig = field(default_factory=FramesConfig)
    rig: RigConfig = field(default_factory=RigConfig)
    render: RenderConfig = field(default_factory=RenderConfig)
    annotation: AnnotationConfig = field(default_factory=AnnotationConfig)
    appearance: AppearanceConfig = field(default_factory=AppearanceConfig)


def load_scene(path_or_name: str | Path, overrides: dict[str, Any] | None = None) -> SceneConfig:
    """Load and validate a preset: a path to a ``.toml`` file or a bare name in ``scenes/``.

    Args:
        overrides: ``{dotted key: value}`` set on the file's tables before they are read
            (``simdata generate --set road.lanes=2``), checked like the file's own values.

    Raises:
        ConfigError: missing file, TOML syntax error, or any value off the schema.
    """
    path = _resolve(path_or_name)
    source = _display(path)
    if not path.is_file():
        known = ", ".join(sorted(p.stem for p in SCENES_DIR.glob("*.toml")))
        raise ConfigError(f"{source}: no such scene file (presets: {known})")
    data = read_toml(path, source)
    if overrides:
        data = override(data, overrides)
        source = f"{source} --set {' '.join(overrides)}"
    return scene_config(data, source, default_name=path.stem)


def scene_config(data: dict, source: str, default_name: str = "") -> SceneConfig:
    """The `SceneConfig` of a parsed preset (``data``: its TOML tables; ``source``: how errors name it)."""
    check_table(data, "", source)
    check_keys(data, [t.name for t in fields(SceneFile)] + list(FAMILIES), "", source)
    f = build(SceneFile, {k: v for k, v in data.items() if k not in FAMILIES}, "", source)
    layouts = build(LayoutConfigs, {k: v for k, v in data.items() if k in FAMILIES}, "", source)
    family = f.scene.family
    if family != "mixture" and "mixture" in data:
        raise ConfigError(f"{source}: mixture: only allowed with scene.family = \"mixture\", "
                          f"got scene.family = \"{family}\"")
    families = f.mixture if family == "mixture" else Choice((family,), (1.0,))
    return SceneConfig(f.scene.name or default_name, family, families, f.road, layouts, f.traffic, f.frames,
                       f.rig, f.render, source, annotation=f.annotation, appearance=f.appearance)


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

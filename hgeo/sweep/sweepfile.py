"""Sweep files: `configs/sweeps/<name>.toml` read and checked, one line per error.

    [sweep]
    name = "traffic_density"        # default: the file stem
    base = "configs/experiments/scenes/cpu_mixture.toml"   # scene preset name or file
    segments = 6                    # segments per set (the interval is over their seeds)
    frames = 5                      # frames per segment
    seed = 300                      # simdata generate --seed: the same segment seeds at every value
    workers = 1                     # simdata generate --workers (optional)

    [sweep.set]                     # optional: scene keys set at every value
    "appearance.look" = "randomised"

    [sweep.factor]
    key = "traffic.vehicles"        # a dotted scene key, a list of them, or one evaluation key
    values = [0, 10, 20, 40]        # one set per value (with a list of keys: one list per value)
    label = "background vehicles"   # the x axis (optional; default the key)
    axis = [0, 10, 20, 40]          # the x positions (optional; default the values' numbers)

A scene key is a dotted path of the scene table (`road.lanes`, `rig.calibration_yaw_deg`): the
value is written into a copy of the base scene and simdata's scene reader checks it. The
evaluation keys change how a set is scored, not the set, so all values share one set:

    eval.drop_cameras   a number k of cameras dropped (the first k of `DROP_ORDER`) or a list of names
    eval.prior_miou     the checkpoint's prior replaced by the `noisy` prior at this target mIoU
    eval.oracle_noise   metres of lateral shift of the oracle (`hgeo oracle --noise`; the oracle only)
"""

from __future__ import annotations

import hashlib
import json
import math
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
SWEEP_DIR = ROOT / 'configs' / 'sweeps'
SCENES_DIR = ROOT / 'simdata' / 'scenes'
EVAL_KEYS = ('eval.drop_cameras', 'eval.prior_miou', 'eval.oracle_noise')
#: the cameras `eval.drop_cameras = k` drops: the first k (the rear first, the front camera last)
DROP_ORDER = ('CAM_BACK', 'CAM_BACK_LEFT', 'CAM_BACK_RIGHT', 'CAM_FRONT_LEFT', 'CAM_FRONT_RIGHT', 'CAM_FRONT')
SWEEP_KEYS = ('name', 'base', 'segments', 'frames', 'seed', 'workers', 'set', 'factor')
FACTOR_KEYS = ('key', 'values', 'label', 'axis')


class SweepError(ValueError):
    """A bad sweep file; the message names the file and the key, in one line."""


@dataclass(frozen=True)
class Factor:
    """`[sweep.factor]`.

    Attributes:
        keys: the dotted keys the values set (one evaluation key, or scene keys).
        values: one entry per set: `{key: value}`.
        label: the x-axis label.
        axis: the x position of each value.
    """

    keys: tuple[str, ...]
    values: tuple[dict, ...]
    label: str
    axis: tuple[float, ...]

    @property
    def evaluation(self) -> str | None:
        """The evaluation key (`eval.*`), or None for a scene factor."""
        return self.keys[0] if self.keys[0] in EVAL_KEYS else None


@dataclass(frozen=True)
class Sweep:
    """A parsed sweep file.

    Attributes:
        name: `[sweep] name`.
        path: the file.
        base: the base scene file.
        segments / frames / seed / workers: what every set is generated with.
        fixed: `[sweep.set]`, dotted scene keys set at every value.
        factor: the factor.
        hash: sha256 (16 hex digits) of what the sets depend on (the file's sets and the base scene).
    """

    name: str
    path: Path
    base: Path
    segments: int
    frames: int
    seed: int
    workers: int
    fixed: dict
    factor: Factor
    hash: str

    def scene_overrides(self, index: int) -> dict:
        """The scene keys of set `index` (the fixed ones and the factor's; none for an evaluation factor)."""
        if self.factor.evaluation:
            return dict(self.fixed)
        return {**self.fixed, **self.factor.values[index]}

    @property
    def set_names(self) -> tuple[str, ...]:
        """The set folder of each value (`base` for every value of an evaluation factor)."""
        if self.factor.evaluation:
            return ('base',) * len(self.factor.values)
        return tuple(f'v{i}' for i in range(len(self.factor.values)))


def resolve(name_or_path) -> Path:
    """`traffic_density` -> configs/sweeps/traffic_density.toml; a path is taken as it is."""
    p = Path(name_or_path)
    if p.suffix == '.toml' or p.exists():
        return p
    return SWEEP_DIR / f'{name_or_path}.toml'


def _base_scene(value, source) -> Path:
    if isinstance(value, str) and value:
        for p in (Path(value), ROOT / value, SCENES_DIR / f'{value}.toml'):
            if p.is_file():
                return p
    known = ', '.join(sorted(p.stem for p in SCENES_DIR.glob('*.toml')))
    raise SweepError(f'{source}: sweep.base: expected a scene file or a preset name ({known}), got {value!r}')


def _int(table: dict, key: str, default, low: int, source) -> int:
    value = table.get(key, default)
    if isinstance(value, bool) or not isinstance(value, int) or value < low:
        raise SweepError(f'{source}: sweep.{key}: expected an integer >= {low}, got {value!r}')
    return value


def _is_number(v) -> bool:
    return isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v)


def _check_eval_value(key: str, value, where: str, source) -> None:
    if key == 'eval.drop_cameras':
        ok = (isinstance(value, int) and not isinstance(value, bool) and 0 <= value <= len(DROP_ORDER)) or (
            isinstance(value, list) and all(isinstance(c, str) and c for c in value) and len(set(value)) == len(value))
        expected = f'a number of cameras in [0, {len(DROP_ORDER)}] or a list of distinct camera names'
    elif key == 'eval.prior_miou':
        ok, expected = _is_number(value) and 0 < value <= 1, 'a target mIoU in (0, 1]'
    else:
        ok, expected = _is_number(value) and value >= 0, 'metres >= 0'
    if not ok:
        raise SweepError(f'{source}: {where}: expected {expected}, got {value!r}')


def _axis_of(key: str, value):
    """The x position a value gives by itself: a number, the first number of a list, the cameras dropped."""
    if _is_number(value):
        return float(value)
    if key == 'eval.drop_cameras' and isinstance(value, list):
        return float(len(value))
    if isinstance(value, list) and value and _is_number(value[0]):
        return float(value[0])
    return None


def _factor(f, source) -> Factor:
    if not isinstance(f, dict):
        raise SweepError(f'{source}: sweep.factor: expected a table (key, values, label, axis)')
    unknown = sorted(set(f) - set(FACTOR_KEYS))
    if unknown:
        raise SweepError(f'{source}: sweep.factor.{unknown[0]}: unknown key (expected one of {", ".join(FACTOR_KEYS)})')
    key = f.get('key')
    keys = [key] if isinstance(key, str) else key
    if not isinstance(keys, list) or not keys or not all(isinstance(k, str) and k and '..' not in k
                                                         and not k.startswith('.') and not k.endswith('.')
                                                         for k in keys):
        raise SweepError(f'{source}: sweep.factor.key: expected a dotted scene key (e.g. "traffic.vehicles"), '
                         f'a list of them, or one of {", ".join(EVAL_KEYS)}, got {key!r}')
    if len(set(keys)) != len(keys):
        raise SweepError(f'{source}: sweep.factor.key: expected distinct keys, got {key!r}')
    evaluation = [k for k in keys if k.startswith('eval.')]
    if evaluation and (len(keys) > 1 or keys[0] not in EVAL_KEYS):
        raise SweepError(f'{source}: sweep.factor.key: expected one evaluation key alone '
                         f'({", ".join(EVAL_KEYS)}), got {key!r}')
    values = f.get('values')
    if not isinstance(values, list) or not values:
        raise SweepError(f'{source}: sweep.factor.values: expected a non-empty list of values, got {values!r}')
    entries = []
    for i, v in enumerate(values):
        where = f'sweep.factor.values[{i}]'
        if isinstance(key, list):
            if not isinstance(v, list) or len(v) != len(keys):
                raise SweepError(f'{source}: {where}: expected a list of {len(keys)} values (one per key of '
                                 f'sweep.factor.key), got {v!r}')
            entry = dict(zip(keys, v, strict=True))
        else:
            entry = {keys[0]: v}
        if evaluation:
            _check_eval_value(keys[0], v, where, source)
        if entry in entries:
            raise SweepError(f'{source}: {where}: expected distinct values, got {v!r} twice')
        entries.append(entry)
    axis = f.get('axis')
    if axis is None:
        axis = [_axis_of(keys[0], v) for v in values]
        if None in axis:
            raise SweepError(f'{source}: sweep.factor.axis: expected a list of {len(values)} numbers (the values '
                             f'are not numbers), got none')
    elif not isinstance(axis, list) or len(axis) != len(values) or not all(_is_number(a) for a in axis):
        raise SweepError(f'{source}: sweep.factor.axis: expected a list of {len(values)} numbers, got {axis!r}')
    label = f.get('label', ', '.join(keys))
    if not isinstance(label, str):
        raise SweepError(f'{source}: sweep.factor.label: expected a string, got {label!r}')
    return Factor(tuple(keys), tuple(entries), label, tuple(float(a) for a in axis))


def _fixed(value, factor: Factor, source) -> dict:
    if value is None:
        return {}
    if not isinstance(value, dict):
        raise SweepError(f'{source}: sweep.set: expected a table of dotted scene keys, got {value!r}')
    for k, v in value.items():
        if isinstance(v, dict):
            raise SweepError(f'{source}: sweep.set.{k}: expected a value for a dotted key ("{k}.x" = ...), '
                             'got a table')
        if k.startswith('eval.'):
            raise SweepError(f'{source}: sweep.set."{k}": expected a scene key, got an evaluation key')
        if k in factor.keys:
            raise SweepError(f'{source}: sweep.set."{k}": expected a key the factor does not set')
    return dict(value)


def load_sweep(name_or_path) -> Sweep:
    """Read and check a sweep file; a `SweepError` naming the file and the key otherwise.

    Scene values are checked by simdata's scene reader when `hgeo sweep prepare` writes them.
    """
    from hgeo.config import ConfigError, read_toml

    path = resolve(name_or_path)
    try:
        table = read_toml(path)
    except ConfigError as e:
        raise SweepError(str(e)) from None
    source = str(path)
    unknown = sorted(set(table) - {'sweep'})
    if unknown:
        raise SweepError(f'{source}: {unknown[0]}: unknown table (expected only [sweep])')
    s = table.get('sweep')
    if not isinstance(s, dict):
        raise SweepError(f'{source}: sweep: expected a table [sweep]')
    unknown = sorted(set(s) - set(SWEEP_KEYS))
    if unknown:
        raise SweepError(f'{source}: sweep.{unknown[0]}: unknown key (expected one of {", ".join(SWEEP_KEYS)})')
    name = s.get('name', path.stem)
    if not isinstance(name, str) or not name or '/' in name or name in ('.', '..'):
        raise SweepError(f'{source}: sweep.name: expected a name (a folder name), got {name!r}')
    base = _base_scene(s.get('base'), source)
    segments = _int(s, 'segments', None, 1, source)
    frames = _int(s, 'frames', None, 1, source)
    seed = _int(s, 'seed', None, 0, source)
    workers = _int(s, 'workers', 1, 1, source)
    factor = _factor(s.get('factor'), source)
    fixed = _fixed(s.get('set'), factor, source)
    h = hashlib.sha256(json.dumps([base.name, segments, frames, seed, fixed, factor.keys, list(factor.values)],
                                  sort_keys=True).encode())
    h.update(base.read_bytes())
    return Sweep(name, path, base, segments, frames, seed, workers, fixed, factor, h.hexdigest()[:16])

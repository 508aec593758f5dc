"""Experiment protocols: `configs/experiments/<name>.toml` read, checked and hashed.

A protocol file holds an ordinary run config (`[data]`, `[model]`, `[train]`: the baseline) and an
`[experiment]` table:

    [experiment]
    name = "cpu"
    seeds = 3                         # seeds per row (train.seed = 0 .. seeds-1), the same for every row
    workers = 1                       # simdata generate --workers when the data is prepared
    every = 100                       # learning curves (benchmarks/learning_curve.py): steps between points
    const_frames = 8                  # ... and the training frames tried as the constant predictor
    # segmenter_config = "configs/segmenter.toml"   # a learned prior's segmenter (prepare trains it)

    [experiment.presets.crossroad]    # a learning curve's data: train (seed 0) and val (seed 1) segments
    scene = "configs/experiments/scenes/cpu_crossroad.toml"
    train_segments = 10
    val_segments = 3
    frames = 10

    [experiment.splits.train]         # train, val (held out: other seeds) and ood (a family train never saw)
    scene = "configs/experiments/scenes/cpu_mixture.toml"
    segments = 24
    frames = 10
    seed = 100

    [experiment.tables.core]          # a table: named rows of dotted config overrides
    baseline = "baseline"             # the row the others are compared with (default: the first)
    missing_views = false             # also score every model with each camera dropped in turn
    [experiment.tables.core.rows]
    baseline = {}
    gal = { "model.gal.enabled" = true }
    untrained = { untrained = true }  # the seeded initial weights, never trained

The `[experiment]` table is read by `simdata.tomlconfig.build` into `ExperimentSpec`: an unknown
key, a missing one or a value of the wrong type is one line naming the file and the key. A row's
overrides are dotted keys of the run config (`simdata.tomlconfig.override`, as `hgeo train --set`);
every row's config is built when the protocol is loaded, so a wrong key or value fails before any
work, naming the file, the row and the key.
The protocol hash is the sha256 of the protocol file and the scene files its splits name.
"""

from __future__ import annotations

import functools
import hashlib
import json
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Annotated

from simdata.tomlconfig import ConfigError, Number, build, check_keys, flatten, override, read_toml, show

ROOT = Path(__file__).resolve().parents[2]
PROTOCOL_DIR = ROOT / 'configs' / 'experiments'
SPLITS = ('train', 'val', 'ood')
#: the simdata split each protocol split is written to (simdata knows train, val and test)
SIMDATA_SPLIT = {'train': 'train', 'val': 'val', 'ood': 'test'}
RESERVED = ('untrained',)
#: what `prepare` trains a learned prior's segmenter with (`[experiment] segmenter_config`)
SEGMENTER_CONFIG = ROOT / 'configs' / 'segmenter.toml'


class ProtocolError(ConfigError):
    """A bad protocol file (or a protocol's data or runs that do not fit it); one line naming the file and the key."""


def _at_least(low: int):
    return Annotated[int, Number(low, integer=True)]


@dataclass(frozen=True)
class SplitSpec:
    """One `[experiment.splits.NAME]` table.

    Attributes:
        scene: scene preset name or TOML path (relative to the repository root).
        segments: segments of the split.
        frames: frames per segment.
        seed: `simdata generate --seed`; distinct per split, so no network is shared between splits.
        name: train, val or ood (the table's name).
    """

    scene: str
    segments: _at_least(1)
    frames: _at_least(1)
    seed: _at_least(0)
    name: str = field(default='', metadata={'toml': False})

    @property
    def scene_path(self) -> str:
        """The scene as `simdata generate` takes it: a path when the file exists, else a preset name."""
        return scene_path(self.scene)


def scene_path(scene: str) -> str:
    """A protocol's scene as `simdata generate` takes it: a path (relative to the repository root)
    when the file exists, else a preset name."""
    p = ROOT / scene
    return str(p) if p.is_file() else scene


@dataclass(frozen=True)
class Preset:
    """One `[experiment.presets.NAME]` table: the data of one learning curve
    (`benchmarks/learning_curve.py --preset NAME`).

    Attributes:
        scene: scene TOML (relative to the repository root) or preset name.
        train_segments: segments of the train split (seed 0).
        val_segments: segments of the held-out val split (seed 1).
        frames: frames per segment.
    """

    scene: str
    train_segments: _at_least(1)
    val_segments: _at_least(1)
    frames: _at_least(1)


@dataclass(frozen=True)
class TableSpec:
    """One `[experiment.tables.NAME]` table as written (`Table` is what it becomes).

    Attributes:
        rows: `{row name: {dotted config key: value}}` (`untrained = true`: the seeded initial weights).
        baseline: the row the others are compared with ('': the first).
        missing_views: score every model also with each camera dropped in turn.
    """

    rows: dict
    baseline: str = ''
    missing_views: bool = False


@dataclass(frozen=True)
class ExperimentSpec:
    """The `[experiment]` table as written.

    Attributes:
        splits: `{train|val|ood: SplitSpec}`, for `hgeo experiment`.
        name: the protocol's name ('': the file stem).
        seeds: seeds per row (train.seed = 0 .. seeds-1).
        workers: `simdata generate --workers` when the data is prepared.
        segmenter_config: the segmenter config `prepare` trains a learned prior's segmenter with.
        tables: `{name: TableSpec}`.
        every: steps between points of a learning curve.
        const_frames: training frames a learning curve tries as the constant predictor.
        presets: `{name: Preset}`: the learning curves' data.
    """

    splits: dict[str, SplitSpec]
    name: str = ''
    seeds: _at_least(1) = 3
    workers: _at_least(1) = 1
    segmenter_config: str = str(SEGMENTER_CONFIG)
    tables: dict[str, TableSpec] = field(default_factory=dict)
    every: _at_least(1) = 100
    const_frames: _at_least(1) = 8
    presets: dict[str, Preset] = field(default_factory=dict)


@dataclass(frozen=True)
class Row:
    """One row of a table.

    Attributes:
        name: the row's name.
        overrides: `{dotted config key: value}` applied to the protocol's run config.
        untrained: score the seeded initial weights (no optimiser step).
        config: the row's flat config (`Config.flat()`) without the seed.
    """

    name: str
    overrides: dict
    untrained: bool
    config: dict


@dataclass(frozen=True)
class Table:
    """One `[experiment.tables.NAME]` table.

    Attributes:
        name: the table's name.
        rows: `{row name: Row}` in file order.
        baseline: the row the paired differences are taken against.
        missing_views: score every model also with each of the six cameras dropped in turn.
    """

    name: str
    rows: dict
    baseline: str
    missing_views: bool


@dataclass(frozen=True)
class Protocol:
    """A parsed protocol file.

    Attributes:
        name: the protocol's name (`[experiment] name`, default the file stem).
        path: the file.
        hash: sha256 (hex) of the file and of the scene files its splits name.
        seeds: seeds per row by default.
        workers: `simdata generate --workers` for `prepare`.
        splits: `{train|val|ood: SplitSpec}`.
        tables: `{name: Table}`.
        run: the raw `[data]`, `[model]`, `[train]` tables (the baseline config).
        segmenter_config: `[experiment] segmenter_config` (a path).
        every: steps between points of a learning curve.
        const_frames: training frames a learning curve tries as the constant predictor.
        presets: `{name: Preset}`.
        pretraining: the `[experiment.pretraining]` table as written, or None; `hgeo.experiment.pretraining.parse`
            checks it (`hgeo experiment` does when it loads the protocol).
    """

    name: str
    path: Path
    hash: str
    seeds: int
    workers: int
    splits: dict
    tables: dict
    run: dict
    segmenter_config: str = str(SEGMENTER_CONFIG)
    every: int = 100
    const_frames: int = 8
    presets: dict = field(default_factory=dict)
    pretraining: dict | None = None

    def table(self, name: str) -> Table:
        if name not in self.tables:
            raise ProtocolError(f'{self.path}: no table experiment.tables.{name} '
                                f'(tables: {", ".join(self.tables) or "none"})')
        return self.tables[name]

    def config(self, overrides: dict | None = None, where: str = 'the run config'):
        """The `hgeo.train.config.Config` of the run tables with `overrides` (`{dotted key: value}`) set."""
        return run_config(self.run, overrides or {}, f'{self.path} {where}' if overrides else str(self.path))


def resolve(name_or_path) -> Path:
    """`cpu` -> configs/experiments/cpu.toml; a path is taken as it is."""
    p = Path(name_or_path)
    if p.suffix == '.toml' or p.exists():
        return p
    return PROTOCOL_DIR / f'{name_or_path}.toml'


def run_config(run: dict, overrides: dict, source: str):
    """The `hgeo.train.config.Config` of the run tables `run` with `overrides` (dotted keys) set
    (`simdata.tomlconfig.override`), checked like the file."""
    from hgeo.train.config import Config

    try:
        return Config.from_dict(override(run, overrides), source)
    except ConfigError as e:
        raise ProtocolError(str(e)) from None


def _rows(spec: TableSpec, run: dict, source: str, where: str) -> dict:
    if not spec.rows:
        raise ProtocolError(f'{source}: {where}.rows: expected a table of rows (name = {{overrides}})')
    rows = {}
    for name, value in spec.rows.items():
        if not isinstance(value, dict):
            raise ProtocolError(f'{source}: {where}.rows.{name}: expected a table of overrides, got {show(value)}')
        flat = flatten(value)
        untrained = flat.pop('untrained', False)
        if not isinstance(untrained, bool):
            raise ProtocolError(f'{source}: {where}.rows.{name}.untrained: expected true or false, got {show(untrained)}')
        config = run_config(run, flat, f'{source} {where}.rows.{name}').flat()
        config.pop('train.seed')
        rows[name] = Row(name, flat, untrained, config)
    return rows


def _file_hash(path: Path, extra: list[Path]) -> str:
    h = hashlib.sha256()
    for p in [path, *extra]:
        h.update(p.name.encode() + b'\0')
        h.update(p.read_bytes())
    return h.hexdigest()


def load_protocol(name_or_path) -> Protocol:
    """Read and check a protocol; a `ProtocolError` naming the file and the key otherwise."""
    path = resolve(name_or_path)
    source = str(path)
    try:
        table = read_toml(path)
        exp = table.pop('experiment', None)
        if not isinstance(exp, dict):
            raise ProtocolError(f'{path}: experiment: expected a table [experiment]')
        if not isinstance(exp.get('splits'), dict):
            raise ProtocolError(f'{path}: experiment.splits: expected the tables train, val and ood')
        check_keys(exp['splits'], SPLITS, 'experiment.splits', source)
        for name in SPLITS:
            if not isinstance(exp['splits'].get(name), dict):
                raise ProtocolError(f'{path}: experiment.splits.{name}: expected a table (scene, segments, frames, seed)')
        pretraining = exp.pop('pretraining', None)
        if pretraining is not None and not isinstance(pretraining, dict):
            raise ProtocolError(f'{path}: experiment.pretraining: expected a table, got {show(pretraining)}')
        spec = build(ExperimentSpec, exp, 'experiment', source)
    except ConfigError as e:
        raise ProtocolError(str(e)) from None
    run = dict(table)
    run_config(run, {}, source)  # the baseline config itself builds
    splits = {name: replace(spec.splits[name], name=name) for name in SPLITS}
    seen = {}
    for s in splits.values():
        key = (s.scene, s.seed)
        if key in seen:
            raise ProtocolError(f'{path}: experiment.splits.{s.name}.seed: {s.seed} with the scene of '
                                f'{seen[key]}: the splits would share networks; give each split its own seed')
        seen[key] = s.name

    tables = {}
    for tname, t in spec.tables.items():
        where = f'experiment.tables.{tname}'
        rows = _rows(t, run, source, where)
        baseline = t.baseline or next(iter(rows))
        if baseline not in rows:
            raise ProtocolError(f'{path}: {where}.baseline: {show(baseline)} is not a row ({", ".join(rows)})')
        tables[tname] = Table(tname, rows, baseline, t.missing_views)

    if 'pretraining' in tables:
        raise ProtocolError(f'{path}: experiment.tables.pretraining: the name belongs to [experiment.pretraining]')
    scenes = sorted({Path(s.scene_path) for s in splits.values() if Path(s.scene_path).is_file()})
    protocol = Protocol(spec.name or path.stem, path, _file_hash(path, scenes), spec.seeds, spec.workers, splits,
                        tables, run, spec.segmenter_config, spec.every, spec.const_frames, spec.presets)
    return replace(protocol, pretraining=pretraining)


def config_hash(config: dict) -> str:
    """sha256 (hex, 16 digits) of a flat config: what makes two runs the same run.

    Keys whose value is the code's default (``hgeo.train.config.Config().flat()``) are left out, so a new
    switch whose default keeps the old behaviour leaves the finished runs valid. Changing a default is
    a change of the code, like any other: it does not change the hash (run ``check`` on fresh runs)."""
    defaults = _default_flat()
    kept = {k: v for k, v in config.items() if k not in defaults or _plain(defaults[k]) != _plain(v)}
    return hashlib.sha256(json.dumps(kept, sort_keys=True, default=list).encode()).hexdigest()[:16]


def _plain(value):
    """A JSON-comparable form of a flat config value (tuples as lists)."""
    return json.loads(json.dumps(value, default=list))


@functools.lru_cache(maxsize=1)
def _default_flat() -> dict:
    from hgeo.train.config import Config

    return Config().flat()


def data_hash(protocol: Protocol) -> str:
    """sha256 (hex, 16 digits) of what the prepared data depends on: the splits and their scene files."""
    h = hashlib.sha256()
    for name, s in sorted(protocol.splits.items()):
        h.update(json.dumps([name, s.scene, s.segments, s.frames, s.seed]).encode())
        p = Path(s.scene_path)
        if p.is_file():
            h.update(p.read_bytes())
    return h.hexdigest()[:16]

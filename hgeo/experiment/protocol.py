"""Experiment protocols: `configs/experiments/<name>.toml` read, checked and hashed.

A protocol file holds an ordinary run config (`[data]`, `[model]`, `[train]`: the baseline) and an
`[experiment]` table:

    [experiment]
    name = "cpu"
    seeds = 3                         # seeds per row (train.seed = 0 .. seeds-1), the same for every row
    workers = 1                       # simdata generate --workers when the data is prepared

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

A row's overrides are keys of `hgeo.config.Config.flat()`; every row's config is built when the
protocol is loaded, so a wrong key or value fails before any work, naming the file and the key.
The protocol hash is the sha256 of the protocol file and the scene files its splits name.
"""

from __future__ import annotations

import copy
import functools
import hashlib
import json
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
PROTOCOL_DIR = ROOT / 'configs' / 'experiments'
SPLITS = ('train', 'val', 'ood')
#: the simdata split each protocol split is written to (simdata knows train, val and test)
SIMDATA_SPLIT = {'train': 'train', 'val': 'val', 'ood': 'test'}
RESERVED = ('untrained',)


class ProtocolError(ValueError):
    """A bad protocol file; the message names the file and the key, in one line."""


@dataclass(frozen=True)
class SplitSpec:
    """One `[experiment.splits.NAME]` table.

    Attributes:
        name: train, val or ood.
        scene: scene preset name or TOML path (relative to the repository root).
        segments: segments of the split.
        frames: frames per segment.
        seed: `simdata generate --seed`; distinct per split, so no network is shared between splits.
    """

    name: str
    scene: str
    segments: int
    frames: int
    seed: int

    @property
    def scene_path(self) -> str:
        """The scene as `simdata generate` takes it: a path when the file exists, else a preset name."""
        p = ROOT / self.scene
        return str(p) if p.is_file() else self.scene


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
    """

    name: str
    path: Path
    hash: str
    seeds: int
    workers: int
    splits: dict
    tables: dict
    run: dict

    def table(self, name: str) -> Table:
        if name not in self.tables:
            raise ProtocolError(f'{self.path}: no table experiment.tables.{name} '
                                f'(tables: {", ".join(self.tables) or "none"})')
        return self.tables[name]


def resolve(name_or_path) -> Path:
    """`cpu` -> configs/experiments/cpu.toml; a path is taken as it is."""
    p = Path(name_or_path)
    if p.suffix == '.toml' or p.exists():
        return p
    return PROTOCOL_DIR / f'{name_or_path}.toml'


def flatten(table: dict, prefix: str = '') -> dict:
    """`{"model": {"gal": {"enabled": true}}}` -> `{"model.gal.enabled": true}` (quoted dotted keys stay)."""
    out = {}
    for k, v in table.items():
        key = f'{prefix}{k}'
        if isinstance(v, dict) and v:
            out.update(flatten(v, key + '.'))
        else:
            out[key] = v
    return out


def _int(value, where: str, source, low: int = 1) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or value < low:
        raise ProtocolError(f'{source}: {where}: expected an integer >= {low}, got {value!r}')
    return value


def row_config(run: dict, overrides: dict, source: str, where: str):
    """The `hgeo.config.Config` of the run tables with `overrides` (dotted keys) applied."""
    from hgeo.config import Config, ConfigError

    try:
        base = Config.from_dict(copy.deepcopy(run), source)
    except ConfigError as e:
        raise ProtocolError(str(e)) from None
    flat = base.flat()
    for key, value in overrides.items():
        if key not in flat:
            raise ProtocolError(f'{source}: {where}: unknown config key {key!r} (a key of the flat config, '
                                'e.g. "model.gal.enabled")')
        flat[key] = list(value) if isinstance(value, tuple) else value
    try:
        return Config.from_flat(flat, f'{source} {where}')
    except ConfigError as e:
        raise ProtocolError(str(e)) from None


def _rows(table: dict, run: dict, source: str, where: str) -> dict:
    rows_table = table.get('rows')
    if not isinstance(rows_table, dict) or not rows_table:
        raise ProtocolError(f'{source}: {where}.rows: expected a table of rows (name = {{overrides}})')
    rows = {}
    for name, value in rows_table.items():
        if not isinstance(value, dict):
            raise ProtocolError(f'{source}: {where}.rows.{name}: expected a table of overrides, got {value!r}')
        flat = flatten(value)
        untrained = flat.pop('untrained', False)
        if not isinstance(untrained, bool):
            raise ProtocolError(f'{source}: {where}.rows.{name}.untrained: expected true/false, got {untrained!r}')
        cfg = row_config(run, flat, source, f'{where}.rows.{name}')
        config = cfg.flat()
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
    from hgeo.config import ConfigError, read_toml

    path = resolve(name_or_path)
    try:
        table = read_toml(path)
    except ConfigError as e:
        raise ProtocolError(str(e)) from None
    exp = table.pop('experiment', None)
    if not isinstance(exp, dict):
        raise ProtocolError(f'{path}: experiment: expected a table [experiment]')
    run = {k: v for k, v in table.items()}
    row_config(run, {}, str(path), 'the run config')  # the baseline config itself builds
    seeds = _int(exp.get('seeds', 3), 'experiment.seeds', path)
    workers = _int(exp.get('workers', 1), 'experiment.workers', path)

    splits = {}
    raw_splits = exp.get('splits')
    if not isinstance(raw_splits, dict):
        raise ProtocolError(f'{path}: experiment.splits: expected the tables train, val and ood')
    for name in SPLITS:
        s = raw_splits.get(name)
        where = f'experiment.splits.{name}'
        if not isinstance(s, dict):
            raise ProtocolError(f'{path}: {where}: expected a table (scene, segments, frames, seed)')
        unknown = sorted(set(s) - {'scene', 'segments', 'frames', 'seed'})
        if unknown:
            raise ProtocolError(f'{path}: unknown key {where}.{unknown[0]} (known: frames, scene, seed, segments)')
        if not isinstance(s.get('scene'), str):
            raise ProtocolError(f'{path}: {where}.scene: expected a preset name or scene file, got {s.get("scene")!r}')
        splits[name] = SplitSpec(name, s['scene'], _int(s.get('segments'), f'{where}.segments', path),
                                 _int(s.get('frames'), f'{where}.frames', path),
                                 _int(s.get('seed'), f'{where}.seed', path, low=0))
    extra = sorted(set(raw_splits) - set(SPLITS))
    if extra:
        raise ProtocolError(f'{path}: unknown key experiment.splits.{extra[0]} (known: {", ".join(SPLITS)})')
    seen = {}
    for s in splits.values():
        key = (s.scene, s.seed)
        if key in seen:
            raise ProtocolError(f'{path}: experiment.splits.{s.name}.seed: {s.seed} with the scene of '
                                f'{seen[key]}: the splits would share networks; give each split its own seed')
        seen[key] = s.name

    tables = {}
    raw_tables = exp.get('tables') or {}
    if not isinstance(raw_tables, dict):
        raise ProtocolError(f'{path}: experiment.tables: expected tables [experiment.tables.NAME]')
    for tname, t in raw_tables.items():
        where = f'experiment.tables.{tname}'
        if not isinstance(t, dict):
            raise ProtocolError(f'{path}: {where}: expected a table')
        unknown = sorted(set(t) - {'rows', 'baseline', 'missing_views'})
        if unknown:
            raise ProtocolError(f'{path}: unknown key {where}.{unknown[0]} (known: baseline, missing_views, rows)')
        rows = _rows(t, run, str(path), where)
        baseline = t.get('baseline', next(iter(rows)))
        if baseline not in rows:
            raise ProtocolError(f'{path}: {where}.baseline: {baseline!r} is not a row ({", ".join(rows)})')
        mv = t.get('missing_views', False)
        if not isinstance(mv, bool):
            raise ProtocolError(f'{path}: {where}.missing_views: expected true/false, got {mv!r}')
        tables[tname] = Table(tname, rows, baseline, mv)

    scenes = sorted({Path(s.scene_path) for s in splits.values() if Path(s.scene_path).is_file()})
    return Protocol(str(exp.get('name', path.stem)), path, _file_hash(path, scenes), seeds, workers, splits,
                    tables, run)


def config_hash(config: dict) -> str:
    """sha256 (hex, 16 digits) of a flat config: what makes two runs the same run.

    Keys whose value is the code's default (``hgeo.config.Config().flat()``) are left out, so a new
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
    from hgeo.config import Config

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

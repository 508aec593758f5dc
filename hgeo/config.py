"""TOML configuration: one builder from TOML tables to frozen dataclasses, and the run's `Config`.

`build(cls, table, where, source)` maps a TOML table onto dataclass `cls`: nested dataclass fields
are nested tables (`[model.gal]`), unknown keys and values of the wrong type (checked against the
resolved annotations: `bev_h = "50"` where an integer is expected) are a `ConfigError` naming the
file, the dotted key and the expected type, in one line. `Tables` gives a dataclass of such tables
(`Config`, `hgeo.segmenter.config.SegmenterConfig`) its `load`, `from_dict`, and the flat
`{"model.gal.enabled": ...}` dict stored in checkpoints (`flat`, `from_flat`).

`Config(data, model, train)` is a training run: `DataConfig`, `ModelConfig`, `TrainConfig`, imported
when first needed (the model's module pulls in torch).
"""

from __future__ import annotations

import dataclasses
import tomllib
import types
import typing
from dataclasses import dataclass, field
from pathlib import Path

if typing.TYPE_CHECKING:
    from hgeo.data.config import DataConfig
    from hgeo.models.config import ModelConfig
    from hgeo.train.config import TrainConfig


class ConfigError(ValueError):
    """A bad config file; the message names the file and the key."""


def _deferred() -> dict:
    """The annotations of `Config`, imported under TYPE_CHECKING only (the model's module pulls in torch)."""
    from hgeo.data.config import DataConfig
    from hgeo.models.config import ModelConfig
    from hgeo.train.config import TrainConfig
    return {'DataConfig': DataConfig, 'ModelConfig': ModelConfig, 'TrainConfig': TrainConfig}


def _field_types(cls) -> dict:
    """Field name -> resolved annotation of dataclass `cls` (the `_deferred` names imported on demand)."""
    try:
        return typing.get_type_hints(cls)
    except NameError:
        return typing.get_type_hints(cls, localns=_deferred())


def _nested_cls(t):
    """The dataclass of annotation `t` (`X` or `X | None`), or None."""
    for c in (t, *typing.get_args(t)):
        if isinstance(c, type) and dataclasses.is_dataclass(c):
            return c
    return None


_UNIONS = (typing.Union, types.UnionType)
_TYPE_NAMES = {bool: 'true/false', int: 'an integer', float: 'a number', str: 'a string'}


def _describe(t) -> str:
    """'an integer', 'a list of numbers', 'a list of 2 integers', ... for an annotation."""
    if t in _TYPE_NAMES:
        return _TYPE_NAMES[t]
    args = typing.get_args(t)
    if typing.get_origin(t) in (tuple, list):
        if len(args) == 2 and args[1] is Ellipsis:
            return f'a list of {_plural(args[0])}'
        if args and len(set(args)) == 1:
            return f'a list of {len(args)} {_plural(args[0])}'
        return 'a list'
    if typing.get_origin(t) in _UNIONS:
        return ' or '.join(_describe(a) for a in args if a is not type(None))
    return getattr(t, '__name__', str(t))


def _plural(t) -> str:
    return {bool: 'true/false values', int: 'integers', float: 'numbers', str: 'strings'}.get(t, _describe(t))


def _typed(value, t, where: str, source: str):
    """``value`` checked against the annotation ``t`` (int -> float where a float is expected, lists -> tuples).

    Raises:
        ConfigError: naming ``source``, the key ``where``, the expected type and the value.
    """
    def bad():
        return ConfigError(f'{source}: {where}: expected {_describe(t)}, got {value!r}')

    if t is typing.Any:
        return tuple(value) if isinstance(value, list) else value
    if t is bool:
        if not isinstance(value, bool):
            raise bad()
        return value
    if t is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise bad()
        return value
    if t is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise bad()
        return float(value)
    if t is str:
        if not isinstance(value, str):
            raise bad()
        return value
    origin, args = typing.get_origin(t), typing.get_args(t)
    if origin in (tuple, list):
        if not isinstance(value, (list, tuple)):
            raise bad()
        if len(args) == 2 and args[1] is Ellipsis:
            items = [args[0]] * len(value)
        elif args:
            if len(value) != len(args):
                raise bad()
            items = list(args)
        else:
            items = [typing.Any] * len(value)
        try:
            return tuple(_typed(v, a, where, source) for v, a in zip(value, items, strict=True))
        except ConfigError:
            raise bad() from None
    if origin in _UNIONS:
        for a in args:
            if a is type(None) and value is None:
                return None
            if a is not type(None):
                try:
                    return _typed(value, a, where, source)
                except ConfigError:
                    continue
        raise bad()
    if origin is dict or t is dict:
        if not isinstance(value, dict):
            raise bad()
        return dict(value)
    return value  # an annotation this checker does not know: the dataclass validates it


def read_toml(path) -> dict:
    """The table of a TOML config file; a missing file or a syntax error is a `ConfigError` naming it."""
    path = Path(path)
    try:
        with open(path, 'rb') as f:
            return tomllib.load(f)
    except FileNotFoundError:
        raise ConfigError(f'{path}: no such config file') from None
    except tomllib.TOMLDecodeError as e:
        raise ConfigError(f"{path}: invalid TOML: {' '.join(str(e).split())}") from None


def build(cls, table: dict, where: str, source: str):
    """Dataclass `cls` from the TOML table `[where]` of `source`, recursing into nested dataclasses.

    Keys left out keep their defaults; the dataclass's own checks (`__post_init__`) run last.

    Raises:
        ConfigError: one line naming `source`, the dotted key and the expected type (or the
            dataclass's own complaint).
    """
    if not isinstance(table, dict):
        raise ConfigError(f'{source}: [{where}] must be a table, got {type(table).__name__}')
    fields = {f.name for f in dataclasses.fields(cls)}
    unknown = sorted(set(table) - fields)
    if unknown:
        raise ConfigError(f'{source}: unknown key {where}.{unknown[0]} (known: {", ".join(sorted(fields))})')
    kwargs = {}
    annotations = _field_types(cls)
    for name, value in table.items():
        key = f'{where}.{name}'
        sub = _nested_cls(annotations[name])
        if sub is not None and isinstance(value, dict):
            kwargs[name] = build(sub, value, key, source)
        elif sub is not None:
            raise ConfigError(f'{source}: {key}: expected a table [{key}], got {value!r}')
        else:
            kwargs[name] = _typed(value, annotations[name], key, source)
    try:
        return cls(**kwargs)
    except (TypeError, ValueError) as e:
        raise ConfigError(f'{source}: [{where}] {" ".join(str(e).split())}') from None


def _flatten(obj, prefix: str, out: dict) -> dict:
    for f in dataclasses.fields(obj):
        v = getattr(obj, f.name)
        key = f'{prefix}.{f.name}'
        if dataclasses.is_dataclass(v):
            _flatten(v, key, out)
        elif isinstance(v, tuple):
            out[key] = list(v)
        elif isinstance(v, dict):
            out[key] = dict(v)
        else:
            out[key] = v
    return out


def _unflatten(flat: dict) -> dict:
    nested: dict = {}
    for key, v in flat.items():
        parts = key.split('.')
        d = nested
        for p in parts[:-1]:
            d = d.setdefault(p, {})
        d[parts[-1]] = v
    return nested


class Tables:
    """A frozen dataclass whose fields are TOML tables (dataclasses), plus ``source: str``, the file
    it was read from. Every table goes through `build`."""

    @classmethod
    def tables(cls) -> tuple[str, ...]:
        return tuple(f.name for f in dataclasses.fields(cls) if f.name != 'source')

    @classmethod
    def from_dict(cls, table: dict, source: str = '<dict>'):
        """From a whole TOML document (missing tables keep their defaults)."""
        names = cls.tables()
        unknown = sorted(set(table) - set(names))
        if unknown:
            raise ConfigError(f'{source}: unknown key {unknown[0]} (known tables: {", ".join(names)})')
        annotations = _field_types(cls)
        parts = {name: build(annotations[name], table.get(name, {}), name, source) for name in names}
        try:
            return cls(**parts, source=source)
        except ValueError as e:  # a check across tables (Config: the BEV grid)
            raise ConfigError(f'{source}: {" ".join(str(e).split())}') from None

    @classmethod
    def load(cls, path):
        return cls.from_dict(read_toml(path), str(path))

    def flat(self) -> dict:
        """``{"model.gal.enabled": True, ...}``: plain values only (checkpoints load with weights_only)."""
        out: dict = {}
        for name in self.tables():
            _flatten(getattr(self, name), name, out)
        return out

    @classmethod
    def from_flat(cls, flat: dict, source: str = '<checkpoint>'):
        return cls.from_dict(_unflatten(flat), source)

    def replace_train(self, **changes):
        return dataclasses.replace(self, train=dataclasses.replace(self.train, **changes))


def _default(name: str):
    return lambda: _deferred()[name]()


@dataclass(frozen=True)
class Config(Tables):
    """A training run: ``[data]``, ``[model]`` and ``[train]`` of one TOML file.

    Attributes:
        data: what the dataset produces, and the BEV grid (``DataConfig``).
        model: the network (``ModelConfig``); its copy of the BEV grid is derived from ``data``
            (``ModelConfig.resolved``: a disagreeing value is an error).
        train: optimisation and bookkeeping (``TrainConfig``).
        source: where it was read from (not compared).
    """

    data: DataConfig = field(default_factory=_default('DataConfig'))
    model: ModelConfig = field(default_factory=_default('ModelConfig'))
    train: TrainConfig = field(default_factory=_default('TrainConfig'))
    source: str = field(default='<defaults>', compare=False)

    def __post_init__(self):
        object.__setattr__(self, 'model', self.model.resolved(self.data))
        if self.model.task == 'lanesegment' and self.train.eval_interval:
            raise ValueError("train.eval_interval: the in-training evaluation scores centerline models only; with "
                             "model.task = 'lanesegment' set it to 0 and score checkpoints with "
                             "`hgeo eval --benchmark lanesegment`")

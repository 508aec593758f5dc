"""Run configuration: `Config(data, model, train)` read from one TOML file.

Every table maps onto a frozen dataclass (`DataConfig`, `ModelConfig`, `TrainConfig`); nested
dataclass fields are nested tables (e.g. `[model.gal]`). Unknown keys are rejected with the file
and the dotted key in the message. `Config.flat()` is the flat `{"model.gal.enabled": ...}` dict
stored in checkpoints; `Config.from_flat` rebuilds it.
"""

from __future__ import annotations

import dataclasses
import tomllib
import typing
from dataclasses import dataclass, field
from pathlib import Path


class ConfigError(ValueError):
    """A bad config file; the message names the file and the key."""


def _data_cls():
    from hgeo.data.config import DataConfig
    return DataConfig


def _model_cls():
    from hgeo.models.config import ModelConfig
    return ModelConfig


def _train_cls():
    from hgeo.train.config import TrainConfig
    return TrainConfig


def _field_types(cls) -> dict:
    try:
        hints = typing.get_type_hints(cls)
    except Exception:  # noqa: BLE001 - unresolvable annotations: fall back to the defaults' types
        hints = {}
    return {f.name: hints.get(f.name, f.type) for f in dataclasses.fields(cls)}


def _nested_cls(cls, f):
    """The dataclass type of field `f` of `cls`, or None."""
    t = _field_types(cls)[f.name]
    if isinstance(t, type) and dataclasses.is_dataclass(t):
        return t
    for arg in typing.get_args(t):
        if isinstance(arg, type) and dataclasses.is_dataclass(arg):
            return arg
    if f.default_factory is not dataclasses.MISSING:
        d = f.default_factory()
        if dataclasses.is_dataclass(d):
            return type(d)
    if f.default is not dataclasses.MISSING and dataclasses.is_dataclass(f.default):
        return type(f.default)
    return None


def _default(f):
    if f.default is not dataclasses.MISSING:
        return f.default
    if f.default_factory is not dataclasses.MISSING:
        return f.default_factory()
    return dataclasses.MISSING


def _coerce(value, default, where: str, source: str):
    if isinstance(value, list):
        value = tuple(_coerce(v, None, where, source) for v in value)
    if isinstance(default, bool) and not isinstance(value, bool):
        raise ConfigError(f'{source}: {where}: expected true/false, got {value!r}')
    if isinstance(default, float) and isinstance(value, int) and not isinstance(value, bool):
        value = float(value)
    return value


def build(cls, table: dict, where: str, source: str):
    """Build dataclass `cls` from a TOML table, recursing into nested dataclasses."""
    if not isinstance(table, dict):
        raise ConfigError(f'{source}: [{where}] must be a table, got {type(table).__name__}')
    fields = {f.name: f for f in dataclasses.fields(cls)}
    unknown = sorted(set(table) - set(fields))
    if unknown:
        raise ConfigError(f'{source}: unknown key {where}.{unknown[0]} (known: {", ".join(sorted(fields))})')
    kwargs = {}
    for name, value in table.items():
        f = fields[name]
        key = f'{where}.{name}'
        sub = _nested_cls(cls, f)
        if sub is not None and isinstance(value, dict):
            kwargs[name] = build(sub, value, key, source)
        else:
            kwargs[name] = _coerce(value, _default(f), key, source)
    try:
        return cls(**kwargs)
    except (TypeError, ValueError) as e:
        raise ConfigError(f'{source}: [{where}] {e}') from e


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


@dataclass(frozen=True)
class Config:
    data: typing.Any = None
    model: typing.Any = None
    train: typing.Any = None
    source: str = field(default='<defaults>', compare=False)

    @classmethod
    def from_dict(cls, table: dict, source: str = '<dict>') -> Config:
        sections = {'data': _data_cls, 'model': _model_cls, 'train': _train_cls}
        unknown = sorted(set(table) - set(sections))
        if unknown:
            raise ConfigError(f'{source}: unknown key {unknown[0]} (known tables: data, model, train)')
        parts = {name: build(get(), table.get(name, {}), name, source) for name, get in sections.items()}
        return cls(**parts, source=source)

    @classmethod
    def load(cls, path) -> Config:
        path = Path(path)
        try:
            with open(path, 'rb') as f:
                table = tomllib.load(f)
        except FileNotFoundError:
            raise ConfigError(f'{path}: no such config file') from None
        except tomllib.TOMLDecodeError as e:
            raise ConfigError(f'{path}: invalid TOML: {e}') from None
        return cls.from_dict(table, str(path))

    def flat(self) -> dict:
        out: dict = {}
        for name in ('data', 'model', 'train'):
            _flatten(getattr(self, name), name, out)
        return out

    @classmethod
    def from_flat(cls, flat: dict, source: str = '<checkpoint>') -> Config:
        return cls.from_dict(_unflatten(flat), source)

    def replace_train(self, **changes) -> Config:
        return dataclasses.replace(self, train=dataclasses.replace(self.train, **changes))


def load_config(path) -> Config:
    return Config.load(path)

"""TOML configuration: one builder from TOML tables to frozen dataclasses.

`build(cls, table, where, source)` maps a TOML table onto dataclass `cls` (`simdata.tomlconfig.build`,
the reader of simdata's scene presets too): nested dataclass fields are nested tables (`[model.gal]`),
unknown keys and values of the wrong type (checked against the resolved annotations: `bev_h = "50"`
where an integer is expected) are a `ConfigError` naming the file, the dotted key and the expected
type, in one line. `Tables` gives a dataclass of such tables (the run's
`hgeo.train.config.Config`, `hgeo.segmenter.config.SegmenterConfig`) its `load`, `from_dict`, and the
flat `{"model.gal.enabled": ...}` dict stored in checkpoints (`flat`, `from_flat`).
"""

from __future__ import annotations

import dataclasses

from simdata import tomlconfig
from simdata.tomlconfig import ConfigError, field_types, read_toml, unflatten


def build(cls, table: dict, where: str, source: str):
    """Dataclass `cls` from the TOML table `[where]` of `source` (`simdata.tomlconfig.build`).

    Raises:
        ConfigError: one line naming `source`, the dotted key and the expected type (or the
            dataclass's own complaint).
    """
    return tomlconfig.build(cls, table, where, source)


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
        tomlconfig.check_table(table, '', source)
        tomlconfig.check_keys(table, names, '', source)
        annotations = field_types(cls)
        parts = {name: build(annotations[name], table.get(name, {}), name, source) for name in names}
        try:
            return cls(**parts, source=source)
        except ValueError as e:  # a check across tables (the run config: the BEV grid)
            raise ConfigError(f'{source}: {" ".join(str(e).split())}') from None

    @classmethod
    def load(cls, path, overrides: dict | None = None):
        """From a TOML file, with ``{dotted key: value}`` overrides (``--set train.lr=1e-3``) set on its
        tables first and checked like the file's own keys."""
        table = read_toml(path)
        if not overrides:
            return cls.from_dict(table, str(path))
        return cls.from_dict(tomlconfig.override(table, overrides), f'{path} --set {" ".join(overrides)}')

    def flat(self) -> dict:
        """``{"model.gal.enabled": True, ...}``: plain values only (checkpoints load with weights_only)."""
        out: dict = {}
        for name in self.tables():
            _flatten(getattr(self, name), name, out)
        return out

    @classmethod
    def from_flat(cls, flat: dict, source: str = '<checkpoint>'):
        return cls.from_dict(unflatten(flat), source)

    def replace_train(self, **changes):
        return dataclasses.replace(self, train=dataclasses.replace(self.train, **changes))

"""TOML tables to frozen dataclasses: the one reader of every config file of simdata and hgeo.

Scene presets (`simdata.config`), run configs (`hgeo.train.config`), segmenter configs and experiment
protocols (`hgeo.experiment.protocol`) are frozen dataclasses whose fields say what a file may
hold. `build(cls, table, where, source)` maps a parsed TOML table onto `cls`, driven by the
resolved field annotations:

- ``bool``, ``int``, ``float`` (an integer is taken), ``str``, ``tuple[...]`` / ``list[...]`` (a
  TOML array, stored as a tuple), ``X | None``, ``dict``;
- a nested dataclass is a sub-table (``[model.gal]``), ``dict[str, X]`` of a dataclass ``X`` a
  table of such sub-tables (``[experiment.splits.train]``);
- ``Annotated[T, spec]``: ``spec.read(value, key, source)`` checks and converts the value
  (`Number`, `OneOf`, `Probability` here; `simdata.config` adds scene ranges and choices);
- a dataclass with a classmethod ``from_toml(table, where, source)`` reads its table itself (it
  may call `build_fields`);
- a field with ``metadata={"toml": False}`` is not a key of the file (filled in by the caller).

A key left out keeps the field's default, so a default is written once, as the field's; a field
without a default is a required key. Unknown keys, wrong types and out-of-range values are a
`ConfigError` of one line naming the file, the dotted key and what was expected::

    scenes/bad.toml: road.lane_width: expected a number or [min, max] in [2.5, 5.0], got "wide"

`override(table, {dotted key: value})` sets keys of a parsed table (``--set road.lanes=2``,
an experiment row); the result goes through the same reader, so an overridden value is checked
like one written in the file and an unknown key is refused the same way.

This module sits below both packages (standard library only): simdata imports it, and hgeo
imports it as one of simdata's public modules (tests/test_import_graph.py, ``SIMDATA_PUBLIC``).
"""

from __future__ import annotations

import copy
import dataclasses
import math
import tomllib
import types
import typing
from pathlib import Path
from typing import Any


class ConfigError(ValueError):
    """A config file could not be read or does not match its schema; one line naming the file and the key."""


def show(value: Any) -> str:
    """A value as an error message quotes it (strings in double quotes, as TOML writes them)."""
    return f'"{value}"' if isinstance(value, str) else repr(value)


def fail(source: str, key: str, expected: str, got: Any) -> ConfigError:
    """``source: key: expected <expected>, got <got>``."""
    return ConfigError(f"{source}: {key}: expected {expected}, got {show(got)}")


def subkey(where: str, name: str) -> str:
    """The dotted key of ``name`` inside table ``where`` (the root table is ``''``)."""
    return f"{where}.{name}" if where else name


def is_number(value: Any) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool)


def is_integer(value: Any) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


# --------------------------------------------------------------------------- files and overrides


def read_toml(path, source: str | None = None) -> dict:
    """The table of a TOML file; a missing file or a syntax error is a `ConfigError` naming it
    (``source``: how messages name the file, default the path)."""
    path = Path(path)
    source = str(path) if source is None else source
    try:
        with open(path, "rb") as f:
            return tomllib.load(f)
    except FileNotFoundError:
        raise ConfigError(f"{source}: no such config file") from None
    except tomllib.TOMLDecodeError as e:
        raise ConfigError(f"{source}: invalid TOML: {' '.join(str(e).split())}") from None


def parse_assignment(text: str) -> tuple[str, Any]:
    """``KEY=VALUE`` (a ``--set`` argument) with VALUE read as TOML (``2``, ``[1, 3]``, ``"sumo"``,
    ``true``, ``{a = 1.0}``); a `ConfigError` naming the text otherwise."""
    key, sep, raw = text.partition("=")
    key = key.strip()
    if not sep or not key or any(not part for part in key.split(".")):
        raise ConfigError(f"--set {text}: expected KEY=VALUE with a dotted KEY (road.lanes=2)")
    try:
        value = tomllib.loads(f"v = {raw.strip()}")["v"]
    except tomllib.TOMLDecodeError:
        raise ConfigError(f"--set {text}: the value is not a TOML value (strings are quoted: "
                          f"{key}=\"{raw.strip()}\")") from None
    return key, value


def parse_assignments(texts) -> dict[str, Any]:
    """`parse_assignment` of each ``--set`` argument, in order (a later key wins)."""
    return dict(parse_assignment(t) for t in texts)


def override(table: dict, overrides: dict[str, Any]) -> dict:
    """A deep copy of the parsed TOML ``table`` with each ``{dotted key: value}`` of ``overrides`` set.

    Missing intermediate tables are created; validation is left to the reader the result goes
    through (`build`), so an unknown key or a bad value is reported as one in the file would be.

    Raises:
        ConfigError: a key runs through a value that is not a table (``road.lanes.x`` with
            ``lanes = 2``).
    """
    out = copy.deepcopy(table)
    for key, value in overrides.items():
        parts = key.split(".")
        node = out
        for i, part in enumerate(parts[:-1]):
            node = node.setdefault(part, {})
            if not isinstance(node, dict):
                raise ConfigError(f"{key}: {'.'.join(parts[:i + 1])} is a value, not a table (got {show(node)})")
        node[parts[-1]] = copy.deepcopy(value)
    return out


def toml_value(value) -> str:
    """``value`` written as a TOML value (a bool, number, string, list or table of them)."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int | float):
        return repr(value)
    if isinstance(value, str):
        return '"' + value.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(value, list | tuple):
        return "[" + ", ".join(toml_value(v) for v in value) + "]"
    if isinstance(value, dict):
        return "{" + ", ".join(f'"{k}" = {toml_value(v)}' for k, v in value.items()) + "}"
    raise TypeError(f"cannot write {value!r} as a TOML value")


def flatten(table: dict, prefix: str = "") -> dict:
    """``{"model": {"gal": {"enabled": true}}}`` -> ``{"model.gal.enabled": true}`` (quoted dotted keys stay)."""
    out = {}
    for k, v in table.items():
        key = f"{prefix}{k}"
        if isinstance(v, dict) and v:
            out.update(flatten(v, key + "."))
        else:
            out[key] = v
    return out


def unflatten(flat: dict) -> dict:
    """The inverse of `flatten`: dotted keys to nested tables."""
    return override({}, flat)


# --------------------------------------------------------------------------- value specs


@dataclasses.dataclass(frozen=True)
class Number:
    """``Annotated[float, Number(lo, hi)]``: a number (``integer``: an integer) in ``[lo, hi]``
    (``hi = None``: ``>= lo``); read as ``float`` (``int``)."""

    lo: float = -math.inf
    hi: float | None = None
    integer: bool = False

    def describe(self) -> str:
        kind = "an integer" if self.integer else "a number"
        if self.hi is None:
            return kind if self.lo == -math.inf else f"{kind} >= {self.lo}"
        bounds = (f"[{int(self.lo)}, {int(self.hi)}]" if self.integer
                  else f"[{float(self.lo)!r}, {float(self.hi)!r}]")
        return f"{kind} in {bounds}"

    def read(self, value: Any, key: str, source: str):
        ok = is_integer(value) if self.integer else is_number(value)
        if not ok or value < self.lo or (self.hi is not None and value > self.hi):
            raise fail(source, key, self.describe(), value)
        return int(value) if self.integer else float(value)


@dataclasses.dataclass(frozen=True)
class OneOf:
    """``Annotated[str, OneOf(names)]``: one of ``names`` (a tuple, or a function giving it)."""

    names: tuple[str, ...] | typing.Callable[[], tuple[str, ...]]

    def read(self, value: Any, key: str, source: str) -> str:
        names = self.names() if callable(self.names) else self.names
        if not isinstance(value, str) or value not in names:
            raise fail(source, key, f"one of {', '.join(names)}", value)
        return value


@dataclasses.dataclass(frozen=True)
class Probability:
    """``Annotated[float, Probability()]``: ``true`` (1), ``false`` (0) or a probability in [0, 1]."""

    def read(self, value: Any, key: str, source: str) -> float:
        if isinstance(value, bool):
            return 1.0 if value else 0.0
        if not is_number(value) or not 0.0 <= value <= 1.0:
            raise fail(source, key, "true, false or a probability in [0, 1]", value)
        return float(value)


# --------------------------------------------------------------------------- the builder


_UNIONS = (typing.Union, types.UnionType)
_TYPE_NAMES = {bool: "true or false", int: "an integer", float: "a number", str: "a string"}


def describe(t) -> str:
    """'an integer', 'a list of numbers', 'a list of 2 integers', ... for an annotation."""
    if t in _TYPE_NAMES:
        return _TYPE_NAMES[t]
    if typing.get_origin(t) is typing.Annotated:
        spec = typing.get_args(t)[1]
        return spec.describe() if hasattr(spec, "describe") else describe(typing.get_args(t)[0])
    args = typing.get_args(t)
    if typing.get_origin(t) in (tuple, list):
        if len(args) == 2 and args[1] is Ellipsis:
            return f"a list of {_plural(args[0])}"
        if args and len(set(args)) == 1:
            return f"a list of {len(args)} {_plural(args[0])}"
        return "a list"
    if typing.get_origin(t) in _UNIONS:
        return " or ".join(describe(a) for a in args if a is not type(None))
    if typing.get_origin(t) is dict or t is dict or (isinstance(t, type) and dataclasses.is_dataclass(t)):
        return "a table"
    return getattr(t, "__name__", str(t))


def _plural(t) -> str:
    return {bool: "true or false values", int: "integers", float: "numbers", str: "strings"}.get(t, describe(t))


def _typed(value, t, key: str, source: str):
    """``value`` checked against the annotation ``t`` (int -> float where a float is expected, lists -> tuples)."""
    def bad():
        return fail(source, key, describe(t), value)

    if t is typing.Any:
        return tuple(value) if isinstance(value, list) else value
    if typing.get_origin(t) is typing.Annotated:
        return typing.get_args(t)[1].read(value, key, source)
    if t is bool:
        if not isinstance(value, bool):
            raise bad()
        return value
    if t is int:
        if not is_integer(value):
            raise bad()
        return value
    if t is float:
        if not is_number(value):
            raise bad()
        return float(value)
    if t is str:
        if not isinstance(value, str):
            raise bad()
        return value
    origin, args = typing.get_origin(t), typing.get_args(t)
    if origin in (tuple, list):
        if not isinstance(value, list | tuple):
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
            return tuple(_typed(v, a, key, source) for v, a in zip(value, items, strict=True))
        except ConfigError:
            raise bad() from None
    if origin in _UNIONS:
        for a in args:
            if a is type(None) and value is None:
                return None
            if a is not type(None):
                try:
                    return _typed(value, a, key, source)
                except ConfigError:
                    continue
        raise bad()
    if origin is dict or t is dict:
        if not isinstance(value, dict):
            raise bad()
        return dict(value)
    return value  # an annotation this checker does not know: the dataclass validates it


def _table_cls(t):
    """The dataclass of annotation ``t`` (``X`` or ``X | None``), or None."""
    for c in (t, *(typing.get_args(t) if typing.get_origin(t) in _UNIONS else ())):
        if isinstance(c, type) and dataclasses.is_dataclass(c):
            return c
    return None


def _table_of_tables(t):
    """``X`` of the annotation ``dict[str, X]`` with a dataclass ``X``, or None."""
    if typing.get_origin(t) is dict:
        args = typing.get_args(t)
        if len(args) == 2 and isinstance(args[1], type) and dataclasses.is_dataclass(args[1]):
            return args[1]
    return None


def toml_fields(cls) -> list[dataclasses.Field]:
    """The fields of dataclass ``cls`` that are keys of its table."""
    return [f for f in dataclasses.fields(cls) if f.metadata.get("toml", True)]


def field_types(cls, localns: dict | None = None) -> dict:
    """Field name -> resolved annotation of dataclass ``cls``."""
    return typing.get_type_hints(cls, localns=localns, include_extras=True)


def check_table(table: Any, where: str, source: str) -> dict:
    """``table`` if it is a table, else a `ConfigError` naming ``where``."""
    if not isinstance(table, dict):
        key = where or "the file"
        raise fail(source, key, f"a table [{where}]" if where else "a table", table)
    return table


def check_keys(table: dict, known, where: str, source: str) -> None:
    """Refuse the first key of ``table`` not in ``known`` (one line: the file, the dotted key, the known keys)."""
    unknown = [k for k in table if k not in known]
    if unknown:
        raise ConfigError(f"{source}: unknown key {subkey(where, unknown[0])} (known: {', '.join(sorted(known))})")


def read_value(t, raw: Any, key: str, source: str, localns: dict | None = None):
    """One value of annotation ``t`` read from the file (sub-tables built, specs applied)."""
    if typing.get_origin(t) is typing.Annotated:
        return _typed(raw, t, key, source)
    sub = _table_cls(t)
    if sub is not None:
        if isinstance(raw, dict):
            return build(sub, raw, key, source, localns)
        raise fail(source, key, f"a table [{key}]", raw)
    each = _table_of_tables(t)
    if each is not None:
        check_table(raw, key, source)
        return {name: build(each, v, subkey(key, name), source, localns) for name, v in raw.items()}
    return _typed(raw, t, key, source)


def build_fields(cls, table: dict, where: str, source: str, localns: dict | None = None, **extra):
    """``cls(**extra, **fields read from table)``: the builder without ``cls``'s own ``from_toml``."""
    check_table(table, where, source)
    fields = toml_fields(cls)
    check_keys(table, {f.name for f in fields}, where, source)
    annotations = field_types(cls, localns)
    kwargs = dict(extra)
    for f in fields:
        key = subkey(where, f.name)
        if f.name in table:
            kwargs[f.name] = read_value(annotations[f.name], table[f.name], key, source, localns)
        elif f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING:
            raise ConfigError(f"{source}: {key}: missing (expected {describe(annotations[f.name])})")
    try:
        return cls(**kwargs)
    except (TypeError, ValueError) as e:
        if isinstance(e, ConfigError):
            raise
        raise ConfigError(f'{source}: [{where}] {" ".join(str(e).split())}') from None


def build(cls, table: dict, where: str, source: str, localns: dict | None = None):
    """Dataclass ``cls`` from the TOML table ``[where]`` of ``source`` (``''``: the whole file).

    Keys left out keep their defaults; the dataclass's own checks (``__post_init__``) run last, and
    their complaint becomes a `ConfigError` too.

    Args:
        localns: names the annotations use that their module imports only for type checking.

    Raises:
        ConfigError: one line naming ``source``, the dotted key and what was expected.
    """
    reader = getattr(cls, "from_toml", None)
    if reader is not None:
        return reader(check_table(table, where, source), where, source)
    return build_fields(cls, table, where, source, localns)

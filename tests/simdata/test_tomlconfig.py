"""simdata.tomlconfig: the TOML-to-dataclass reader of every config file, and the dotted overrides."""

from dataclasses import dataclass, field
from typing import Annotated

import pytest

from simdata.tomlconfig import (
    ConfigError,
    Number,
    OneOf,
    build,
    override,
    parse_assignment,
    parse_assignments,
    toml_value,
    unflatten,
)


@dataclass(frozen=True)
class _Split:
    scene: str
    segments: Annotated[int, Number(1, integer=True)]
    name: str = field(default='', metadata={'toml': False})


@dataclass(frozen=True)
class _Doc:
    splits: dict[str, _Split]
    kind: Annotated[str, OneOf(('a', 'b'))] = 'a'
    rate: Annotated[float, Number(0.0, 1.0)] = 0.5


def test_tables_of_tables_specs_and_defaults():
    doc = build(_Doc, {'splits': {'train': {'scene': 'x', 'segments': 2}}, 'rate': 1}, '', 'f.toml')
    assert doc == _Doc({'train': _Split('x', 2)}, 'a', 1.0) and type(doc.rate) is float


@pytest.mark.parametrize('table, message', [
    ({}, 'f.toml: splits: missing (expected a table)'),
    ({'splits': {'t': {'scene': 'x'}}}, 'f.toml: splits.t.segments: missing (expected an integer >= 1)'),
    ({'splits': {'t': {'scene': 'x', 'segments': 0}}}, 'f.toml: splits.t.segments: expected an integer >= 1, got 0'),
    ({'splits': {'t': {'scene': 'x', 'segments': 1, 'name': 'n'}}},
     'f.toml: unknown key splits.t.name (known: scene, segments)'),
    ({'splits': {}, 'kind': 'c'}, 'f.toml: kind: expected one of a, b, got "c"'),
    ({'splits': {}, 'rate': 2}, 'f.toml: rate: expected a number in [0.0, 1.0], got 2'),
    ({'splits': 3}, 'f.toml: splits: expected a table [splits], got 3'),
])
def test_errors_are_one_line_naming_the_file_and_the_key(table, message):
    with pytest.raises(ConfigError) as e:
        build(_Doc, table, '', 'f.toml')
    assert str(e.value) == message


def test_override_sets_dotted_keys_on_a_copy():
    table = {'road': {'lanes': 2}, 'scene': {'name': 'x'}}
    out = override(table, {'road.lanes': [1, 3], 'rig.image_size': [64, 36], 'scene.name': 'y'})
    assert out == {'road': {'lanes': [1, 3]}, 'scene': {'name': 'y'}, 'rig': {'image_size': [64, 36]}}
    assert table == {'road': {'lanes': 2}, 'scene': {'name': 'x'}}  # the input is left alone
    with pytest.raises(ConfigError, match=r'^road\.lanes\.x: road\.lanes is a value, not a table \(got 2\)$'):
        override(table, {'road.lanes.x': 1})
    assert unflatten({'a.b': 1, 'a.c': 2}) == {'a': {'b': 1, 'c': 2}}


@pytest.mark.parametrize('value', [2, 1e-3, -0.5, True, 'sumo', 'a "quoted" \\ path', [1, 3], [[1, 2], ['x']],
                                   {'crossroad': 1.0, 'grid': 2}])
def test_toml_values_read_back_as_written(value):
    assert parse_assignment(f'k={toml_value(value)}') == ('k', value)


def test_assignments():
    assert parse_assignments(['road.lanes=2', 'road.junction = "priority"', 'road.lanes=3']) == {
        'road.lanes': 3, 'road.junction': 'priority'}
    for bad, match in (('road.lanes', 'expected KEY=VALUE'), ('=2', 'expected KEY=VALUE'),
                       ('road..lanes=2', 'expected KEY=VALUE'), ('road.junction=priority', 'not a TOML value')):
        with pytest.raises(ConfigError, match=match):
            parse_assignment(bad)

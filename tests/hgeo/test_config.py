"""hgeo.config: one TOML -> dataclass builder (types checked, one-line errors naming file and dotted key)
shared by the run config and the segmenter config; the flat checkpoint form round-trips."""

import typing
from dataclasses import dataclass, field

import pytest

from hgeo.config import ConfigError, Tables, build
from hgeo.data.config import DataConfig, PriorConfig
from hgeo.models.config import ModelConfig
from hgeo.segmenter.config import SegmenterConfig
from hgeo.train.config import Config, TrainConfig


@dataclass(frozen=True)
class _Inner:
    n: int = 1
    xs: tuple[float, ...] = ()


@dataclass(frozen=True)
class _Outer:
    name: str = 'a'
    pair: tuple[int, int] = (1, 2)
    maybe: float | None = None
    inner: _Inner = field(default_factory=_Inner)

    def __post_init__(self):
        if self.pair[0] > self.pair[1]:
            raise ValueError(f'outer.pair must be increasing,\ngot {self.pair}')


@dataclass(frozen=True)
class _Doc(Tables):
    outer: _Outer = field(default_factory=_Outer)
    train: _Inner = field(default_factory=_Inner)
    source: str = field(default='<defaults>', compare=False)


def test_build_converts_lists_and_ints_and_recurses():
    got = build(_Outer, {'pair': [3, 4], 'maybe': 2, 'inner': {'xs': [1, 2.5]}}, 'outer', 'f.toml')
    assert got == _Outer(pair=(3, 4), maybe=2.0, inner=_Inner(xs=(1.0, 2.5)))
    assert type(got.maybe) is float and type(got.inner.xs[0]) is float
    assert build(_Outer, {}, 'outer', 'f.toml') == _Outer()


@pytest.mark.parametrize('table, key, expected', [
    ({'name': 3}, 'outer.name', 'a string'),
    ({'pair': [1, 2, 3]}, 'outer.pair', 'a list of 2 integers'),
    ({'pair': [1, 2.5]}, 'outer.pair', 'a list of 2 integers'),
    ({'maybe': 'x'}, 'outer.maybe', 'a number'),
    ({'inner': {'n': True}}, 'outer.inner.n', 'an integer'),
    ({'inner': {'xs': ['a']}}, 'outer.inner.xs', 'a list of numbers'),
    ({'inner': 5}, 'outer.inner', 'a table [outer.inner]'),
])
def test_wrong_types_name_file_key_and_type_in_one_line(table, key, expected):
    with pytest.raises(ConfigError) as e:
        build(_Outer, table, 'outer', 'f.toml')
    msg = str(e.value)
    assert msg.startswith(f'f.toml: {key}: expected {expected}, got ') and '\n' not in msg


def test_unknown_keys_and_the_dataclass_own_checks_are_one_line():
    with pytest.raises(ConfigError, match=r'^f\.toml: unknown key outer\.inner\.m \(known: n, xs\)$'):
        build(_Outer, {'inner': {'m': 1}}, 'outer', 'f.toml')
    with pytest.raises(ConfigError) as e:
        build(_Outer, {'pair': [5, 4]}, 'outer', 'f.toml')
    assert str(e.value) == 'f.toml: [outer] outer.pair must be increasing, got (5, 4)'
    with pytest.raises(ConfigError, match=r'^f\.toml: unknown key bogus \(known: outer, train\)$'):
        _Doc.from_dict({'bogus': {}}, 'f.toml')


def test_tables_load_flat_and_back(tmp_path):
    path = tmp_path / 'doc.toml'
    path.write_text('[outer]\npair = [0, 9]\n[outer.inner]\nxs = [0.5]\n[train]\nn = 4\n')
    doc = _Doc.load(path)
    assert doc == _Doc(outer=_Outer(pair=(0, 9), inner=_Inner(xs=(0.5,))), train=_Inner(n=4))
    assert doc.source == str(path)
    flat = doc.flat()
    assert flat == {'outer.name': 'a', 'outer.pair': [0, 9], 'outer.maybe': None, 'outer.inner.n': 1,
                    'outer.inner.xs': [0.5], 'train.n': 4, 'train.xs': []}
    assert _Doc.from_flat(flat) == doc
    assert doc.replace_train(n=7).train == _Inner(n=7) and doc.replace_train(n=7).outer == doc.outer


def test_run_config_fields_are_typed_and_built_by_build():
    hints = typing.get_type_hints(Config, localns={'DataConfig': DataConfig, 'ModelConfig': ModelConfig,
                                                   'TrainConfig': TrainConfig})
    assert hints['data'] is DataConfig and hints['model'] is ModelConfig and hints['train'] is TrainConfig
    cfg = Config()
    assert isinstance(cfg.data, DataConfig) and isinstance(cfg.train, TrainConfig)
    assert cfg == Config.from_dict({})  # the model's BEV grid is resolved from [data] either way
    assert cfg.model.bev_x_range == (-cfg.data.bev_range[0], cfg.data.bev_range[0])
    cfg = Config.from_dict({'data': {'prior': {'source': 'gt', 'target_miou': 1}}})
    assert cfg.data.prior == PriorConfig(source='gt', target_miou=1.0)
    with pytest.raises(ConfigError, match=r'^r\.toml: data\.prior\.seed: expected an integer, got 1\.5$'):
        Config.from_dict({'data': {'prior': {'seed': 1.5}}}, 'r.toml')


def test_a_flat_config_without_newer_keys_loads_with_their_defaults():
    """A checkpoint written before a key existed (here: the last key of each table left out)."""
    flat = Config.from_dict({'train': {'lr': 1e-3}}).flat()
    old = {k: v for k, v in flat.items() if k not in ('train.cpu_mkldnn', 'data.prior.segmenter')}
    cfg = Config.from_flat(old, 'old.pt config')
    assert cfg.train.lr == 1e-3 and cfg.flat() == flat


def test_segmenter_config_uses_the_same_builder():
    cfg = SegmenterConfig.from_dict({'train': {'crop': [64, 32]}}, 's.toml')
    assert cfg.train.crop == (64, 32) and SegmenterConfig.from_flat(cfg.flat()) == cfg
    assert cfg.flat()['train.crop'] == [64, 32]
    with pytest.raises(ConfigError, match=r'^s\.toml: model\.blocks: expected an integer, got .two.$'):
        SegmenterConfig.from_dict({'model': {'blocks': 'two'}}, 's.toml')

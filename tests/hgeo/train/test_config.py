import pytest

from hgeo.config import Config, ConfigError
from hgeo.train.config import TrainConfig

ROOT = __import__('pathlib').Path(__file__).resolve().parents[3]


@pytest.mark.parametrize('name', ['tiny', 'base'])
def test_shipped_configs_load_and_roundtrip(name):
    cfg = Config.load(ROOT / 'configs' / f'{name}.toml')
    assert isinstance(cfg.train, TrainConfig)
    flat = cfg.flat()
    assert 'model.gal.enabled' in flat and 'train.lr' in flat and 'data.prior.source' in flat
    assert Config.from_flat(flat) == cfg


@pytest.mark.parametrize('text, key', [
    ('[train]\nlr = 1e-3\nbogus = 1\n', 'train.bogus'),
    ('[model]\nwidth = 3\n', 'model.width'),
    ('[model.gal]\nenable = true\n', 'model.gal.enable'),
    ('[data.prior]\nsorce = "gt"\n', 'data.prior.sorce'),
    ('[optim]\nlr = 1\n', 'optim'),
])
def test_unknown_key_names_file_and_key(tmp_path, text, key):
    path = tmp_path / 'bad.toml'
    path.write_text(text)
    with pytest.raises(ConfigError) as e:
        Config.load(path)
    assert str(path) in str(e.value) and key in str(e.value)


def test_bad_values_and_missing_file(tmp_path):
    path = tmp_path / 'c.toml'
    path.write_text('[train]\nbatch_size = 0\n')
    with pytest.raises(ConfigError, match='batch_size'):
        Config.load(path)
    path.write_text('[train]\namp = 1\n')
    with pytest.raises(ConfigError, match='train.amp'):
        Config.load(path)
    with pytest.raises(ConfigError, match='no such config file'):
        Config.load(tmp_path / 'missing.toml')


def test_int_given_for_float_is_accepted(tmp_path):
    path = tmp_path / 'c.toml'
    path.write_text('[train]\nlr = 1\ngrad_clip = 0\n')
    cfg = Config.load(path)
    assert cfg.train.lr == 1.0 and isinstance(cfg.train.lr, float)

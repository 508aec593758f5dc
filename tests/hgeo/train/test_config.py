import math
import os
import subprocess
import sys

import pytest

from hgeo.config import ConfigError
from hgeo.train.config import Config, TrainConfig

ROOT = __import__('pathlib').Path(__file__).resolve().parents[3]


@pytest.mark.parametrize('name', ['tiny', 'base'])
def test_shipped_configs_load_and_roundtrip(name):
    cfg = Config.load(ROOT / 'configs' / f'{name}.toml')
    assert isinstance(cfg.train, TrainConfig)
    flat = cfg.flat()
    assert 'model.gal.enabled' in flat and 'train.lr' in flat and 'data.prior.source' in flat
    assert Config.from_flat(flat) == cfg


def test_the_run_config_reads_and_validates_without_torch():
    """Reading a run config (and `hgeo.data`'s and `hgeo.models`' configs) imports no torch."""
    code = ("import sys; from hgeo.train.config import Config; from hgeo.data import DataConfig; "
            "from hgeo.models import ModelConfig; "
            f"cfg = Config.load({str(ROOT / 'configs' / 'tiny.toml')!r}); assert Config.from_flat(cfg.flat()) == cfg; "
            "sys.exit('torch' in sys.modules)")
    env = {**os.environ, 'PYTHONPATH': str(ROOT)}
    run = subprocess.run([sys.executable, '-c', code], env=env, capture_output=True, text=True, check=False)
    assert run.returncode == 0, run.stderr[-2000:] or 'torch was imported'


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


def test_base_follows_the_paper_and_topologic_schedule():
    cfg = Config.load(ROOT / 'configs' / 'base.toml')
    assert cfg.train.epochs == 24 and cfg.train.batch_size == 4
    assert math.isclose(cfg.train.lr, 2e-4 * cfg.train.batch_size / 8)  # TopoLogic: 2e-4 at batch 8, linear
    assert cfg.train.backbone_lr_mult == 0.1
    assert cfg.model.loss_weights.topo_ll == cfg.model.loss_weights.topo_lt == 5.0
    assert cfg.model.loss_weights.alpha == 1.0 and cfg.model.loss_weights.beta == 0.1
    assert cfg.model.cross_attention == 'deformable' and cfg.model.gal.attention == 'masked'
    assert cfg.model.gal.max_occupied == 0 and cfg.model.gcl.temperature == 1.0


@pytest.mark.parametrize('name', ['tiny', 'base'])
def test_shipped_configs_take_the_grid_from_data(name):
    cfg = Config.load(ROOT / 'configs' / f'{name}.toml')
    X, Y = cfg.data.bev_range
    assert cfg.model.x_range == (-X, X) and cfg.model.y_range == (-Y, Y)
    assert cfg.model.num_prior_channels == len(cfg.data.prior.classes)

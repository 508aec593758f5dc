"""A tiny protocol, prepared once per test module (real SUMO + Mitsuba at 64x36): the smoke protocol with
three training frames and a table whose rows read two distinct priors (`gt`, `noisy`) and two that
read none (`none`, `control = zero`)."""

from __future__ import annotations

from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[3]
SMOKE = ROOT / 'configs' / 'experiments' / 'smoke.toml'
PRIORS_TABLE = """
[experiment.tables.priors]
[experiment.tables.priors.rows]
baseline = {}
gal = { "model.gal.enabled" = true }
noisy = { "data.prior.source" = "noisy" }
none = { "data.prior.source" = "none" }
zeroed = { "data.prior.control" = "zero" }
"""
#: frames per split of the tiny protocol (simdata split names)
FRAMES = {'train': 3, 'val': 1, 'test': 1}


@pytest.fixture(scope='module')
def tiny_frames() -> dict:
    """`{simdata split: frames}` of the tiny protocol."""
    return dict(FRAMES)


@pytest.fixture(scope='module')
def tiny_protocol(tmp_path_factory) -> Path:
    text = SMOKE.read_text()
    head, sep, rest = text.partition('[experiment.splits.train]')
    rest = rest.replace('frames = 2', f'frames = {FRAMES["train"]}', 1)
    text = (head + sep + rest).replace('\n[data]\n', PRIORS_TABLE + '\n[data]\n', 1)
    path = tmp_path_factory.mktemp('protocol') / 'tiny.toml'
    path.write_text(text)
    return path


@pytest.fixture(scope='module')
def prepared(tiny_protocol, tmp_path_factory) -> Path:
    """`hgeo experiment prepare` of the tiny protocol (its data folder)."""
    pytest.importorskip('mitsuba')
    pytest.importorskip('libsumo')
    from hgeo.experiment.prepare import prepare
    from hgeo.experiment.protocol import load_protocol

    data = tmp_path_factory.mktemp('tiny') / 'data'
    prepare(load_protocol(tiny_protocol), data, echo=lambda line: None)
    return data


_SMOKE_DATA: dict = {}  # the prepared smoke folder, shared by the modules of one pytest run


@pytest.fixture(scope='module')
def smoke_data(tmp_path_factory) -> Path:
    """`hgeo experiment prepare --protocol smoke` (its splits and its pretraining targets), made once per
    pytest run and shared by the modules that read it (`test_smoke`, `test_pretraining`)."""
    pytest.importorskip('mitsuba')
    pytest.importorskip('libsumo')
    from hgeo.cli import main

    if 'path' not in _SMOKE_DATA:
        out = tmp_path_factory.mktemp('smoke') / 'data'
        assert main(['experiment', 'prepare', '--protocol', 'smoke', '--out', str(out)]) == 0
        _SMOKE_DATA['path'] = out
    return _SMOKE_DATA['path']

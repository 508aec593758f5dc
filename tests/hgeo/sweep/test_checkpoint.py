"""A checkpoint scored by `hgeo sweep run` on a rendered tiny set (real SUMO + Mitsuba at 64x36): the
evaluation factors reach the model (cameras dropped, the prior degraded), the oracle stays at 1.0
beside it, and the checkpoint's scores are reused."""

from __future__ import annotations

import json
import pickle

import numpy as np
import pytest
import torch

from hgeo.config import read_toml
from hgeo.sweep.prepare import prepare
from hgeo.sweep.run import predictors, run_sweep
from hgeo.sweep.sweepfile import load_sweep
from hgeo.train.checkpoint import load_checkpoint
from hgeo.train.config import Config

from .conftest import HEAD, ROOT, write_sweep

RENDERED = HEAD.replace('"render.enabled" = false', '"rig.image_size" = [64, 36]\n"render.spp" = 1')


@pytest.fixture(scope='module')
def untrained(sweep_dir):
    """The seeded initial weights of the smoke protocol's model with GAL (it reads the prior) as a
    checkpoint (step 0)."""
    from hgeo.train.factory import build_model

    table = read_toml(ROOT / 'configs' / 'experiments' / 'smoke.toml')
    table.pop('experiment')
    table['model']['gal']['enabled'] = True
    cfg = Config.from_dict(table, 'smoke.toml')
    torch.manual_seed(0)
    model, _, _ = build_model(cfg.model)
    path = sweep_dir / 'untrained' / 'last.pt'
    path.parent.mkdir()
    torch.save({'model': model.state_dict(), 'config': cfg.flat(), 'step': 0}, path)
    return path


@pytest.fixture(scope='module')
def rendered(sweep_dir):
    """`{name: (sweep, data)}` of two evaluation factors on one rendered set each."""
    pytest.importorskip('mitsuba')
    out = {}
    for name, factor in (('cams', 'key = "eval.drop_cameras"\nvalues = [0, 6]\n'),
                         ('prior', 'key = "eval.prior_miou"\nvalues = [1.0, 0.3]\n')):
        sweep = load_sweep(write_sweep(sweep_dir, name, factor, RENDERED))
        data = sweep_dir / name / 'data'
        prepare(sweep, data, echo=lambda line: None)
        out[name] = (sweep, data)
    return out


def _points(path):
    sub = pickle.loads(path.read_bytes())
    return np.concatenate([np.asarray(lane['points']).ravel() for r in sub['results'].values()
                           for lane in r['predictions']['lane_centerline']])


def test_dropped_cameras_reach_the_model(rendered, untrained, sweep_dir):
    sweep, data = rendered['cams']
    out = sweep_dir / 'cams' / 'results'
    rep = run_sweep(sweep, data, out, predictors([f'untrained={untrained}'], oracle=True), echo=lambda line: None)
    assert [p['DET_l']['mean'] for p in rep['predictors']['oracle']['points']] == pytest.approx([1.0, 1.0])
    points = rep['predictors']['untrained']['points']
    assert points[0]['evaluation']['drop_cameras'] == []
    assert len(points[1]['evaluation']['drop_cameras']) == 6
    for p in points:
        assert 0.0 <= p['pooled']['DET_l'] < 1.0 and p['segments'] == 2
    scores = out / 'scores' / 'untrained'
    assert json.loads((scores / 'v1-eval.json').read_text())['drop_cams'] == points[1]['evaluation']['drop_cameras']
    assert not np.allclose(_points(scores / 'v0-eval.pkl'), _points(scores / 'v1-eval.pkl'))
    again = run_sweep(sweep, data, out, predictors([f'untrained={untrained}'], oracle=True), echo=lambda line: None)
    assert again['counts'] == {'scored': 0, 'reused': 4}


def test_the_prior_is_replaced_by_the_noisy_prior(rendered, untrained, sweep_dir):
    sweep, data = rendered['prior']
    out = sweep_dir / 'prior' / 'results'
    run_sweep(sweep, data, out, predictors([str(untrained)], oracle=False), echo=lambda line: None)
    scores = out / 'scores' / 'untrained'  # named after its run folder
    for miou in (1.0, 0.3):
        config = load_checkpoint(scores / f'prior-{miou:g}.pt')['config']
        assert config['data.prior.source'] == 'noisy' and config['data.prior.target_miou'] == miou
    assert not np.allclose(_points(scores / 'v0-eval.pkl'), _points(scores / 'v1-eval.pkl'))

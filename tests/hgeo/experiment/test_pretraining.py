"""The pretraining table end to end on the smoke protocol (real SUMO + Mitsuba, real training):
prepare writes the targets, run pretrains and fine-tunes against scratch, report gathers the curves;
plus the table's checks, which need no data."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import torch

from hgeo.cli import main

ROOT = Path(__file__).resolve().parents[3]
SMOKE = ROOT / 'configs' / 'experiments' / 'smoke.toml'


@pytest.fixture(scope='module')
def data(smoke_data):
    return smoke_data


@pytest.fixture(scope='module')
def runs(data, tmp_path_factory):
    out = tmp_path_factory.mktemp('pretraining') / 'runs'
    assert main(['experiment', 'run', '--protocol', 'smoke', '--table', 'pretraining', '--data', str(data),
                 '--runs', str(out), '--workers', '2']) == 0
    return out


def _weights(run: Path) -> dict:
    from hgeo.train.checkpoint import load_checkpoint
    return load_checkpoint(run / 'train' / 'last.pt')['model']


def test_prepare_writes_each_target(data):
    for shift, cams in (('family', 'CAM_FRONT'), ('rig', 'ring_front_center')):  # 2 train frames, 1 val
        root = data / 'shifts' / shift
        assert json.loads((root / 'shift.json').read_text())['shift'] == shift
        assert len(list((root / 'train').glob(f'*/image/{cams}/*.jpg'))) == 2
        assert len(list((root / 'val').glob(f'*/image/{cams}/*.jpg'))) == 1
        assert list((root / 'train').glob('*/prior/*/*.npz'))  # the table's prior, cached
        refs = json.loads((root / 'references' / 'val.json').read_text())['references']
        assert set(refs) == {'constant', 'nearest_prior'} and 0 <= refs['constant']['metrics']['DET_l'] <= 1


def test_fine_tuning_starts_from_the_pretrained_weights(runs):
    pt = runs / 'pretraining'
    for seed in (0, 1):
        pre = _weights(pt / 'pretrain' / f'seed{seed}')
        assert json.loads((pt / 'pretrain' / f'seed{seed}' / 'metrics.json').read_text())['step'] == 2
        zero = _weights(pt / 'family' / 'zero_shot' / f'seed{seed}')
        assert zero.keys() == pre.keys() and all(torch.equal(zero[k], pre[k]) for k in pre)
        rig = _weights(pt / 'rig' / 'zero_shot' / f'seed{seed}')  # seven cameras: all but the camera embedding
        differ = [k for k in pre if rig[k].shape != pre[k].shape or not torch.equal(rig[k], pre[k])]
        assert differ == ['bev_encoder.cam_embed']
        frozen = _weights(pt / 'family' / 'finetune_backbone_1' / f'seed{seed}')
        moved = _weights(pt / 'family' / 'finetune_none_1' / f'seed{seed}')
        backbone = [k for k in pre if k.startswith('backbone.')]
        assert backbone and all(torch.equal(frozen[k], pre[k]) for k in backbone)  # buffers included
        assert not all(torch.equal(moved[k], pre[k]) for k in backbone)
        assert not all(torch.equal(frozen[k], pre[k]) for k in pre if k.startswith('decoder.'))
        scratch = _weights(pt / 'family' / 'scratch_1' / f'seed{seed}')
        assert not all(torch.equal(scratch[k], pre[k]) for k in pre if k.startswith('decoder.'))


def test_runs_record_curves_on_the_first_frames(runs):
    run = runs / 'pretraining' / 'family' / 'scratch_1' / 'seed0'
    spec = json.loads((run / 'run.json').read_text())
    assert spec['config']['train.frames'] == 1 and spec['init_from'] is None
    m = json.loads((run / 'metrics.json').read_text())
    assert [p['step'] for p in m['curve']] == [1, 2] and set(m['scores']) == {'val'}
    ft = json.loads((runs / 'pretraining' / 'rig' / 'finetune_none_1' / 'seed1' / 'run.json').read_text())
    assert ft['init_from'].endswith('pretraining/pretrain/seed1/train/last.pt') and ft['config']['train.lr'] == 5e-4


def test_report_and_resume(data, runs, tmp_path, capsys):
    assert main(['experiment', 'run', '--protocol', 'smoke', '--table', 'pretraining', '--data', str(data),
                 '--runs', str(runs)]) == 0
    out = capsys.readouterr().out
    assert 'started' not in out and '0 done' in out  # every run is reused
    assert main(['experiment', 'report', '--protocol', 'smoke', '--table', 'pretraining', '--runs', str(runs),
                 '--data', str(data), '--results', str(tmp_path)]) == 0
    report = json.loads((tmp_path / 'pretraining.json').read_text())
    assert set(report['shifts']) == {'family', 'rig'} and not report['missing']
    for entry in report['shifts'].values():
        assert entry['zero_shot']['stats']['DET_l']['n'] == 2
        assert set(entry['references']) == {'constant', 'nearest_prior'}
        for arms in entry['frames'].values():
            assert set(arms) == {'scratch', 'finetune_none', 'finetune_backbone'}
            ft = arms['finetune_none']
            assert ft['diff']['DET_l']['n'] == 2 and ft['verdict']['DET_l']
            assert ft['steps_to_scratch']['of'] == 2 and ft['gain_over_zero_shot']['DET_l']['n'] == 2
            assert ft['curve']['steps'] == [0, 1, 2] and arms['scratch']['curve']['steps'] == [1, 2]
    assert (tmp_path / 'pretraining.png').stat().st_size > 0
    assert '**family**' in (tmp_path / 'pretraining.md').read_text()


def _protocol(tmp_path, old: str, new: str) -> Path:
    text = SMOKE.read_text()
    assert old in text
    path = tmp_path / 'bad.toml'
    path.write_text(text.replace(old, new, 1))
    return path


@pytest.mark.parametrize('old, new, key', [
    ('every = 1\n', 'every = 3\n', 'experiment.pretraining.every'),
    ('frames = [1]', 'frames = [1, 5]', 'experiment.pretraining.shifts.family.train_segments'),
    ('frames = [1]', 'frames = [0]', 'experiment.pretraining.frames'),
    ('finetune = { "train.lr" = 5e-4 }', 'finetune = { "train.lr" = -1.0 }', 'train.lr'),
    ('seed = 20\n', 'seed = 20\ncolour = 1\n', 'colour'),
])
def test_a_bad_table_names_the_key(tmp_path, old, new, key):
    from hgeo.experiment.pretraining import parse
    from hgeo.experiment.protocol import ProtocolError, load_protocol

    protocol = load_protocol(_protocol(tmp_path, old, new))
    with pytest.raises(ProtocolError, match=key.replace('.', r'\.')):
        parse(protocol)
    assert main(['experiment', 'report', '--protocol', str(protocol.path), '--table', 'core',
                 '--runs', str(tmp_path)]) == 2  # every command checks the table first


def test_plan_refuses_unknown_choices(tmp_path):
    from hgeo.experiment.pretraining import plan
    from hgeo.experiment.protocol import ProtocolError, load_protocol

    protocol = load_protocol('smoke')
    runs = plan(protocol, tmp_path, tmp_path, shifts=['family'], frames=[1], freeze=['none'])
    assert [(p.arm, p.frames, p.seed) for p in runs] == [
        ('pretrain', 0, 0), ('pretrain', 0, 1), ('zero_shot', 0, 0), ('zero_shot', 0, 1),
        ('scratch', 1, 0), ('scratch', 1, 1), ('finetune_none', 1, 0), ('finetune_none', 1, 1)]
    assert plan(protocol, tmp_path, tmp_path, pretrained='/x/seed{seed}.pt')[0].spec['init_from'] == '/x/seed0.pt'
    zero = [p.spec['config_hash'] for p in runs if p.arm == 'zero_shot']
    alone = plan(protocol, tmp_path, tmp_path, shifts=['family'], freeze=['backbone'])
    assert [p.spec['config_hash'] for p in alone if p.arm == 'zero_shot'] == zero  # the same runs either way
    for kw, flag in (({'shifts': ['look']}, '--shifts'), ({'frames': [3]}, '--frames'), ({'freeze': ['bev']}, '--freeze')):
        with pytest.raises(ProtocolError, match=flag):
            plan(protocol, tmp_path, tmp_path, **kw)


def test_steps_to_reach():
    from hgeo.experiment.pretraining_report import steps_to_reach

    curve = [{'step': 0, 'DET_l': 0.1}, {'step': 100, 'DET_l': 0.3}, {'step': 200, 'DET_l': 0.2}]
    assert steps_to_reach(curve, 0.1) == 0
    assert steps_to_reach(curve, 0.25) == 100
    assert steps_to_reach(curve, 0.31) is None

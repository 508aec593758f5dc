"""The smoke protocol end to end (real SUMO + Mitsuba, real training): prepare, run, resume, report,
check; a failed run is reported while the others finish; check fails on a changed model."""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import pytest

from hgeo.cli import main

ROOT = Path(__file__).resolve().parents[3]
SMOKE = ROOT / 'configs' / 'experiments' / 'smoke.toml'


def _digest(folder: Path) -> dict:
    return {str(p.relative_to(folder)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(folder.rglob('*')) if p.is_file()}


@pytest.fixture(scope='module')
def data(smoke_data):
    return smoke_data


@pytest.fixture(scope='module')
def runs(data, tmp_path_factory):
    out = tmp_path_factory.mktemp('experiment') / 'runs'
    assert main(['experiment', 'run', '--protocol', 'smoke', '--table', 'core', '--data', str(data),
                 '--runs', str(out), '--workers', '2']) == 0
    return out


def test_prepare_splits_and_group_statistics(data, capsys):
    record = json.loads((data / 'experiment.json').read_text())
    assert set(record['splits']) == {'train', 'val', 'ood'}
    for name, split in record['splits'].items():
        g = split['groups']
        assert g['frames'] == split['frames'] and g['lanes'] == g['curved'] + g['G_l1'] + g['G_l2'] > 0, name
        assert len(list((data / split['simdata_split']).glob('*/image/CAM_FRONT/*.jpg'))) == split['frames']
    assert record['splits']['train']['groups']['frames_with_negatives'] == 2  # a junction: GCL has negatives
    before = _digest(data)
    assert main(['experiment', 'prepare', '--protocol', 'smoke', '--out', str(data)]) == 0  # again: same bytes
    assert _digest(data) == before
    assert 'G_l1' in capsys.readouterr().out


def test_run_report_resume_and_check(data, runs, tmp_path, capsys):
    for row in ('baseline', 'gal'):
        for seed in (0, 1):
            run = runs / 'core' / row / f'seed{seed}'
            m = json.loads((run / 'metrics.json').read_text())
            assert m['step'] == 3 and m['seed'] == seed and (run / 'train' / 'last.pt').exists()
            assert set(m['scores']) == {'val', 'ood'} and m['params'] > 0
            assert json.loads((run / 'run.json').read_text())['config']['train.seed'] == seed
    results = tmp_path / 'results'
    assert main(['experiment', 'report', '--protocol', 'smoke', '--table', 'core', '--runs', str(runs),
                 '--results', str(results)]) == 0
    report = json.loads((results / 'core.json').read_text())
    assert report['protocol'] == 'smoke' and len(report['protocol_hash']) == 64 and report['git_revision']
    gal = report['rows']['gal']
    assert gal['seeds'] == [0, 1] and gal['val']['DET_l']['n'] == 2
    assert gal['val']['OLS']['verdict'] in ('better', 'worse', 'no detectable difference')
    assert gal['params']['mean'] > report['rows']['baseline']['params']['mean']  # GAL adds a module
    assert (results / 'core.png').stat().st_size > 1000 and '| `gal` | 2 |' in (results / 'core.md').read_text()

    # resume: finished runs are reused; a run without metrics.json is finished from its checkpoint
    seed1 = runs / 'core' / 'gal' / 'seed1'
    log_lines = (seed1 / 'train' / 'metrics.jsonl').read_text()
    (seed1 / 'metrics.json').unlink()
    capsys.readouterr()
    assert main(['experiment', 'run', '--protocol', 'smoke', '--table', 'core', '--data', str(data),
                 '--runs', str(runs)]) == 0
    out = capsys.readouterr().out
    assert out.count(': reused') == 3 and 'gal seed 1: done' in out and '1 done, 3 reused, 0 failed' in out
    assert (seed1 / 'train' / 'metrics.jsonl').read_text() == log_lines  # not trained again

    # check against the stored report: the same runs pass
    assert main(['experiment', 'check', '--protocol', 'smoke', '--table', 'core', '--runs', str(runs),
                 '--against', str(results / 'core.json')]) == 0
    assert 'ok: 0 of' in capsys.readouterr().out


def test_missing_views_reuse_the_training_of_another_table(data, runs, capsys):
    capsys.readouterr()
    assert main(['experiment', 'run', '--protocol', 'smoke', '--table', 'missing_views', '--data', str(data),
                 '--runs', str(runs), '--rows', 'baseline', '--seeds', '1']) == 0
    assert 'its training and scores are reused' in capsys.readouterr().out
    core = json.loads((runs / 'core' / 'baseline' / 'seed0' / 'metrics.json').read_text())
    mv = json.loads((runs / 'missing_views' / 'baseline' / 'seed0' / 'metrics.json').read_text())
    assert mv['config_hash'] == core['config_hash'] and mv['scores']['ood'] == core['scores']['ood']
    val = mv['scores']['val']
    assert set(val) == {'all', 'CAM_FRONT', 'CAM_FRONT_RIGHT', 'CAM_FRONT_LEFT', 'CAM_BACK', 'CAM_BACK_LEFT',
                        'CAM_BACK_RIGHT'} and val['all'] == core['scores']['val']['all']
    log = (runs / 'missing_views' / 'baseline' / 'seed0' / 'train' / 'metrics.jsonl').read_text()
    assert log == (runs / 'core' / 'baseline' / 'seed0' / 'train' / 'metrics.jsonl').read_text()  # not retrained


def test_failed_run_is_reported_and_check_fails_on_a_changed_model(data, runs, tmp_path, capsys):
    # a changed model (half the width) and a row that fails at its first frame (a missing segmenter)
    text = SMOKE.read_text().replace('embed_dim = 32', 'embed_dim = 16').replace('ffn_dim = 64', 'ffn_dim = 32')
    text = text.replace('gal = { "model.gal.enabled" = true }',
                        'bad = { "data.prior.source" = "learned", "data.prior.segmenter" = "no/such/segmenter.pt" }', 1)
    changed = tmp_path / 'changed.toml'
    changed.write_text(text)
    runs2 = tmp_path / 'runs'
    assert main(['experiment', 'run', '--protocol', str(changed), '--table', 'core', '--data', str(data),
                 '--runs', str(runs2), '--seeds', '1', '--workers', '2']) == 1
    out = capsys.readouterr().out
    assert '1 done, 0 reused, 1 failed' in out and 'failed: bad seed 0:' in out and 'no/such/segmenter.pt' in out
    assert (runs2 / 'core' / 'baseline' / 'seed0' / 'metrics.json').exists()  # the other run finished
    assert 'segmenter' in (runs2 / 'core' / 'bad' / 'seed0' / 'error.txt').read_text()

    stored = tmp_path / 'core.json'
    assert main(['experiment', 'report', '--protocol', 'smoke', '--table', 'core', '--runs', str(runs),
                 '--results', str(tmp_path)]) == 0
    capsys.readouterr()
    assert main(['experiment', 'check', '--protocol', str(changed), '--table', 'core', '--runs', str(runs2),
                 '--against', str(stored), '--rows', 'baseline']) == 1
    out = capsys.readouterr().out
    assert 'moved: baseline params' in out and 'FAILED' in out

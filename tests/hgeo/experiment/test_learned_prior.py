"""The controls row `prior = learned` of an experiment: `prepare` trains the segmenter a row names
inside the prepared data (real SUMO + Mitsuba renders of the smoke protocol, a 3-step segmenter),
and the row's runs read it from there."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from hgeo.cli import main

ROOT = Path(__file__).resolve().parents[3]
SMOKE = ROOT / 'configs' / 'experiments' / 'smoke.toml'
SEGMENTER = ROOT / 'configs' / 'experiments' / 'segmenter_smoke.toml'  # trains in seconds
LEARNED = """
[experiment.tables.controls]
baseline = "prior_learned"
[experiment.tables.controls.rows]
prior_learned = { "data.prior.source" = "learned", "data.prior.segmenter" = "segmenter/last.pt" }
"""


def _protocol(tmp: Path, rows: str = LEARNED) -> Path:
    seg = SEGMENTER
    text = SMOKE.read_text().replace('"configs/experiments/scenes/', f'"{ROOT}/configs/experiments/scenes/')
    text = text.replace('[experiment]\n', f'[experiment]\nsegmenter_config = "{seg}"\n', 1)
    text = text.replace('\n[data]\n', rows + '\n[data]\n', 1)
    path = tmp / 'learned.toml'
    path.write_text(text)
    return path


def test_prepare_trains_the_segmenter_the_runs_read(tmp_path, capsys):
    pytest.importorskip('mitsuba')
    pytest.importorskip('libsumo')
    protocol, data, runs = _protocol(tmp_path), tmp_path / 'data', tmp_path / 'runs'
    assert main(['experiment', 'prepare', '--protocol', str(protocol), '--out', str(data)]) == 0
    assert 'segmenter/last.pt: hgeo segmenter train' in capsys.readouterr().out
    ckpt = data / 'segmenter' / 'last.pt'
    assert ckpt.is_file()
    assert main(['experiment', 'run', '--protocol', str(protocol), '--table', 'controls', '--data', str(data),
                 '--runs', str(runs), '--seeds', '1']) == 0
    run = runs / 'controls' / 'prior_learned' / 'seed0'
    metrics = json.loads((run / 'metrics.json').read_text())
    assert metrics['step'] == 3 and set(metrics['scores']) == {'val', 'ood'}
    stored = json.loads((run / 'train' / 'config.json').read_text())['config']
    assert stored['data.prior.source'] == 'learned' and stored['data.prior.segmenter'] == str(ckpt.resolve())
    before = ckpt.read_bytes()
    capsys.readouterr()
    assert main(['experiment', 'prepare', '--protocol', str(protocol), '--out', str(data)]) == 0
    assert 'segmenter/last.pt: kept' in capsys.readouterr().out and ckpt.read_bytes() == before


def test_a_segmenter_path_outside_the_data_is_refused(tmp_path):
    from hgeo.experiment.prepare import learned_segmenters
    from hgeo.experiment.protocol import ProtocolError, load_protocol

    for bad in ('../seg/last.pt', 'seg/model.pt'):
        rows = LEARNED.replace('segmenter/last.pt', bad)
        with pytest.raises(ProtocolError, match=r"row prior_learned: data.prior.segmenter .* expected DIR/last.pt"):
            learned_segmenters(load_protocol(_protocol(tmp_path, rows)))
    absolute = LEARNED.replace('segmenter/last.pt', str(tmp_path / 'seg' / 'last.pt'))
    assert learned_segmenters(load_protocol(_protocol(tmp_path, absolute))) == []  # the user's own file
    assert learned_segmenters(load_protocol(SMOKE)) == []

"""End to end: simdata renders 4 frames (real SUMO + Mitsuba, 128x72, 1 spp, crossroad), `hgeo train`
overfits them with configs/tiny.toml (GAL and GCL on), `hgeo eval` scores them: DET_l >= 0.5."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
TINY = ROOT / 'configs' / 'tiny.toml'

PRESET = """
[scene]
name = "e2e"
family = "crossroad"

[road]
lanes = 1
lane_width = 3.5
speed = 10.0
junction = "traffic_light"
crosswalks = true
length = 100.0

[crossroad]
turn_lane = true
turn_lane_length = 25.0

[traffic]
vehicles = 4
ego_speed_factor = 1.0
tls_cycle = 60.0

[frames]
hz = 2.0
count = 4

[render]
enabled = true
spp = 1
resolution_scale = 0.08   # 1600x900 -> 128x72
"""


@pytest.fixture(scope='module')
def scenes(tmp_path_factory):
    pytest.importorskip('mitsuba')
    pytest.importorskip('libsumo')
    from simdata.generate import GenerateJob, generate

    tmp = tmp_path_factory.mktemp('e2e')
    preset = tmp / 'e2e.toml'
    preset.write_text(PRESET)
    out = tmp / 'data'
    generate(GenerateJob(scene=str(preset), out=out, split='train', frames=4, segments=1, seed=3, render=True),
             progress=False)
    assert len(list((out / 'train').glob('*/image/CAM_FRONT/*.jpg'))) == 4
    return out


def test_train_then_eval_overfits_four_frames(scenes, tmp_path):
    from hgeo.cli import main
    from hgeo.config import Config

    cfg = Config.load(TINY)
    assert cfg.model.gal.enabled and cfg.model.gcl.gad and cfg.model.gcl.contrastive
    run = tmp_path / 'run'
    start = time.perf_counter()
    assert main(['train', '--config', str(TINY), '--data', str(scenes), '--out', str(run), '--no-progress']) == 0
    train_s = time.perf_counter() - start
    metrics_path = tmp_path / 'metrics.json'
    assert main(['eval', '--ckpt', str(run / 'last.pt'), '--data', str(scenes), '--split', 'train',
                 '--out', str(metrics_path)]) == 0
    total_s = time.perf_counter() - start
    metrics = json.loads(metrics_path.read_text())
    print(f'e2e: DET_l {metrics["DET_l"]:.3f}, TOP_ll {metrics["TOP_ll"]:.3f}, OLS {metrics["OLS"]:.3f}; '
          f'train {train_s:.0f} s, train+eval {total_s:.0f} s')
    assert metrics['frames'] == 4 and metrics['step'] == cfg.train.steps
    assert metrics['DET_l'] >= 0.5, metrics
    assert (tmp_path / 'metrics.pkl').exists()

    # the same checkpoint with the back cameras dropped still evaluates (images zeroed)
    assert main(['eval', '--ckpt', str(run / 'last.pt'), '--data', str(scenes), '--split', 'train',
                 '--drop-cams', 'CAM_BACK,CAM_BACK_LEFT,CAM_BACK_RIGHT']) == 0


def test_cli_errors_are_one_line_exit_2(scenes, tmp_path, capsys):
    from hgeo.cli import main

    assert main(['train', '--config', str(tmp_path / 'none.toml'), '--data', str(scenes), '--out',
                 str(tmp_path / 'r')]) == 2
    bad = tmp_path / 'bad.toml'
    bad.write_text('[train]\nstepz = 3\n')
    assert main(['train', '--config', str(bad), '--data', str(scenes), '--out', str(tmp_path / 'r')]) == 2
    assert main(['eval', '--ckpt', str(tmp_path / 'missing.pt'), '--data', str(scenes)]) == 2
    assert main(['train', '--data', str(scenes), '--out', str(tmp_path / 'fresh'), '--resume']) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 4 and all(line.startswith('hgeo ') for line in err)
    assert 'train.stepz' in err[1] and str(bad) in err[1]


def test_torchrun_two_ranks_train_the_real_model(scenes, tmp_path):
    """`torchrun --nproc_per_node 2 -m hgeo.cli train` (gloo on CPU): one result line and one checkpoint
    holding both ranks' RNG states."""
    from hgeo.train.checkpoint import load_checkpoint

    run = tmp_path / 'ddp'
    cmd = [sys.executable, '-m', 'torch.distributed.run', '--standalone', '--nproc_per_node', '2', '-m', 'hgeo.cli',
           'train', '--config', str(TINY), '--data', str(scenes), '--out', str(run), '--steps', '4', '--no-progress']
    proc = subprocess.run(cmd, env={**os.environ, 'OMP_NUM_THREADS': '1'}, capture_output=True, text=True,
                          timeout=300, cwd=ROOT, check=False)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    lines = [line for line in proc.stdout.splitlines() if line.startswith('hgeo train:')]
    assert len(lines) == 1 and lines[0].startswith('hgeo train: step 4,')
    ckpt = load_checkpoint(run / 'last.pt')
    assert ckpt['step'] == 4 and len(ckpt['rng_ranks']) == 2

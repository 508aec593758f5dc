"""End to end: simdata renders 4 frames (real SUMO + Mitsuba, 128x72, 1 spp, the crossroad of
configs/overfit_scene.toml), `hgeo train` overfits them with configs/tiny.toml (GAL and GCL on),
`hgeo eval` scores them.

The overfit check holds for any correct implementation on any CPU: the model has a query for
every GT lane, and the assertions are relative (trained far above the untrained model, the total
loss falls and the lane-point loss by a large factor) plus an absolute DET_l floor far below the minimum that
benchmarks/overfit.py measures over 5 seeds x 1 and 2 torch threads. Threads and deterministic
algorithms are pinned for the test."""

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
SCENE = ROOT / 'configs' / 'overfit_scene.toml'

DET_L_FLOOR = 0.25  # absolute floor: far below the benchmark's minimum over seeds and thread counts
DET_L_GAIN = 0.2  # trained DET_l - untrained DET_l
LANE_PTS_FALL = 2.0  # first / last logged lane-point loss (the total is dominated by the contrastive term)


@pytest.fixture(scope='module')
def scenes(tmp_path_factory):
    pytest.importorskip('mitsuba')
    pytest.importorskip('libsumo')
    from simdata.generate import GenerateJob, generate

    out = tmp_path_factory.mktemp('e2e') / 'data'
    generate(GenerateJob(scene=str(SCENE), out=out, split='train', frames=4, segments=1, seed=3, render=True),
             progress=False)
    assert len(list((out / 'train').glob('*/image/CAM_FRONT/*.jpg'))) == 4
    return out


@pytest.fixture
def pinned():
    """One torch thread and deterministic algorithms, restored after. One thread: the suite runs two
    test processes on two cores, and two threads per process then spin against each other (a step
    took 5-13 s instead of 0.4 s)."""
    import torch
    threads, det = torch.get_num_threads(), torch.are_deterministic_algorithms_enabled()
    torch.set_num_threads(1)
    torch.use_deterministic_algorithms(True, warn_only=True)
    yield
    torch.set_num_threads(threads)
    torch.use_deterministic_algorithms(det)


def _max_lanes(data: Path) -> int:
    return max(len(json.loads(p.read_text())['annotation']['lane_centerline'])
               for p in data.glob('train/*/info/*[0-9].json'))


def test_train_then_eval_overfits_four_frames(scenes, tmp_path, pinned):
    from hgeo.cli import main
    from hgeo.experiment.references import untrained_checkpoint
    from hgeo.train.config import Config
    from hgeo.train.run_log import logged

    cfg = Config.load(TINY)
    assert cfg.model.gal.enabled and cfg.model.gcl.gad and cfg.model.gcl.contrastive
    assert _max_lanes(scenes) <= min(cfg.model.num_queries, cfg.data.max_lanes), 'a query for every GT lane'

    def det_l(ckpt, name):
        out = tmp_path / f'{name}.json'
        assert main(['eval', '--ckpt', str(ckpt), '--data', str(scenes), '--out', str(out)]) == 0  # the one split
        return json.loads(out.read_text())

    untrained = det_l(untrained_checkpoint(cfg, tmp_path / 'untrained.pt'), 'untrained')['DET_l']
    run = tmp_path / 'run'
    start = time.perf_counter()
    assert main(['train', '--config', str(TINY), '--data', str(scenes), '--out', str(run), '--no-progress']) == 0
    train_s = time.perf_counter() - start
    metrics = det_l(run / 'last.pt', 'metrics')
    losses, pts = logged(run), logged(run, 'lane_pts')
    print(f'e2e: DET_l {metrics["DET_l"]:.3f} (untrained {untrained:.3f}), TOP_ll {metrics["TOP_ll"]:.3f}, '
          f'OLS {metrics["OLS"]:.3f}; loss {losses[0]:.3f} -> {losses[-1]:.3f}, lane_pts {pts[0]:.3f} -> '
          f'{pts[-1]:.3f}; train {train_s:.0f} s')
    assert metrics['frames'] == 4 and metrics['step'] == cfg.train.steps and metrics['split'] == 'train'
    assert losses[-1] < losses[0] and pts[-1] * LANE_PTS_FALL <= pts[0], (losses, pts)
    assert metrics['DET_l'] >= untrained + DET_L_GAIN, (untrained, metrics)
    assert metrics['DET_l'] >= DET_L_FLOOR, metrics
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


def test_in_training_eval_scores_the_model_as_hgeo_eval_scores_its_checkpoint(scenes, tmp_path, pinned):
    """`train.eval_interval`: the evaluation logged at the last step, run on the model in memory, is
    what `hgeo eval` gives for the checkpoint written at that step."""
    from hgeo.train.config import Config
    from hgeo.train.evaluate import evaluate
    from hgeo.train.loop import train

    cfg = Config.load(TINY).replace_train(steps=4, eval_interval=2, log_interval=1)
    run = tmp_path / 'run'
    train(cfg, scenes, run, progress=False)
    logged = [r for r in map(json.loads, (run / 'metrics.jsonl').read_text().splitlines()) if 'eval' in r]
    assert [r['step'] for r in logged] == [2, 4] and 'error' not in logged[-1]['eval']
    assert logged[-1]['eval'] == evaluate(run / 'last.pt', scenes, split=cfg.train.eval_split, progress=False)

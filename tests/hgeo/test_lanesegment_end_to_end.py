"""End to end for the lane-segment benchmark: simdata renders 4 frames (real SUMO + Mitsuba, 128x72,
the crossroad of configs/overfit_scene.toml), `hgeo train` overfits them with
configs/lanesegment_tiny.toml (the lane-segment model, GAL and GCL on), `hgeo eval --benchmark
lanesegment` writes the official submission and scores it.

The assertions are relative, for any correct implementation on any CPU: the trained model far above
the untrained one on AP_ls (the untrained one scores about 0), the centerline and boundary losses
falling by a large factor; no timing. Threads and deterministic algorithms are pinned for the test."""

from __future__ import annotations

import json
import pickle
from pathlib import Path

from tests.hgeo.test_end_to_end import pinned, scenes  # noqa: F401 - the shared fixtures

ROOT = Path(__file__).resolve().parents[2]
CONFIG = ROOT / 'configs' / 'lanesegment_tiny.toml'

AP_LS_GAIN = 0.3  # trained AP_ls - untrained AP_ls (measured: 0.78 against 0.0 at seed 0, 1 thread)
POINTS_FALL = 2.0  # first / last logged centerline (and boundary) loss


def _max_segments(data: Path) -> int:
    from hgeo.data.segments import segment_targets
    return max(len(segment_targets(json.loads(p.read_text())['annotation'], 10_000)['segments'])
               for p in data.glob('train/*/info/*-ls.json'))


def test_train_then_eval_overfits_four_frames(scenes, tmp_path, pinned):  # noqa: F811
    from hgeo.cli import main
    from hgeo.experiment.references import untrained_checkpoint
    from hgeo.metrics import check_submission
    from hgeo.train.config import Config
    from hgeo.train.run_log import logged as logged_losses

    cfg = Config.load(CONFIG)
    assert cfg.model.task == 'lanesegment' and cfg.model.gal.enabled and cfg.model.gcl.gad
    assert _max_segments(scenes) <= min(cfg.model.num_queries, cfg.data.max_lanes), 'a query for every GT segment'

    def score(ckpt, name):
        out = tmp_path / f'{name}.json'
        assert main(['eval', '--ckpt', str(ckpt), '--data', str(scenes), '--benchmark', 'lanesegment',
                     '--out', str(out)]) == 0
        return json.loads(out.read_text()), pickle.loads(out.with_suffix('.pkl').read_bytes())

    untrained, _ = score(untrained_checkpoint(cfg, tmp_path / 'untrained.pt'), 'untrained')
    run = tmp_path / 'run'
    assert main(['train', '--config', str(CONFIG), '--data', str(scenes), '--out', str(run), '--no-progress']) == 0
    metrics, sub = score(run / 'last.pt', 'trained')
    centre, boundary = logged_losses(run, 'ls_centerline'), logged_losses(run, 'ls_boundary')
    print(f'lane-segment e2e: AP_ls {metrics["AP_ls"]:.3f} (untrained {untrained["AP_ls"]:.3f}), AP_ped '
          f'{metrics["AP_ped"]:.3f}, mAP {metrics["mAP"]:.3f}, TOP_lsls {metrics["TOP_lsls"]:.3f}; ls_centerline '
          f'{centre[0]:.3f} -> {centre[-1]:.3f}, ls_boundary {boundary[0]:.3f} -> {boundary[-1]:.3f}')
    assert metrics['frames'] == 4 and metrics['step'] == cfg.train.steps and metrics['split'] == 'train'
    assert centre[-1] * POINTS_FALL <= centre[0] and boundary[-1] * POINTS_FALL <= boundary[0], (centre, boundary)
    assert metrics['AP_ls'] >= untrained['AP_ls'] + AP_LS_GAIN, (untrained, metrics)
    check_submission(sub, list(sub['results']), 'lanesegment')  # the oracle's validation

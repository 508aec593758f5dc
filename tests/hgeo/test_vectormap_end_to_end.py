"""End to end for the vector-map benchmark: simdata renders 4 frames of one segment at 2 Hz (real SUMO +
Mitsuba, 128x72, the crossroad of configs/overfit_scene.toml), `hgeo train` overfits them with
configs/vectormap_tiny.toml (the vector-map model, GAL on), `hgeo eval --benchmark vectormap` writes the
`vectors` submission and scores it; the streaming switch trains on clips of consecutive frames and
evaluates with its memory carried over the segment.

The assertions are relative, for any correct implementation on any CPU: the trained model far above
the untrained one on mAP (the untrained one scores about 0), the point loss falling by a large factor;
no timing. Threads and deterministic algorithms are pinned for the test."""

from __future__ import annotations

import json
import pickle
from pathlib import Path

from tests.hgeo.test_end_to_end import pinned, scenes  # noqa: F401 - the shared fixtures

ROOT = Path(__file__).resolve().parents[2]
CONFIG = ROOT / 'configs' / 'vectormap_tiny.toml'

MAP_GAIN = 0.1  # trained mAP - untrained mAP
POINTS_FALL = 2.0  # first / last logged point loss
STEPS = 300


def _score(main, ckpt, data, out):
    assert main(['eval', '--ckpt', str(ckpt), '--data', str(data), '--benchmark', 'vectormap', '--out', str(out)]) == 0
    return json.loads(out.read_text()), pickle.loads(out.with_suffix('.pkl').read_bytes())


def test_train_then_eval_overfits_four_frames(scenes, tmp_path, pinned):  # noqa: F811
    from hgeo.cli import main
    from hgeo.data.vectors import vector_targets
    from hgeo.experiment.references import untrained_checkpoint
    from hgeo.metrics import check_submission
    from hgeo.train.config import Config
    from hgeo.train.run_log import logged as logged_losses

    cfg = Config.load(CONFIG)
    assert cfg.model.task == 'vectormap' and cfg.model.gal.enabled and not cfg.model.vectormap.streaming
    most = max(len(vector_targets(json.loads(p.read_text())['annotation'], 20, 10_000)['vectors'])
               for p in scenes.glob('train/*/info/*-ls.json'))
    assert 0 < most <= min(cfg.model.num_queries, cfg.data.max_lanes), 'a query for every GT element'
    untrained, _ = _score(main, untrained_checkpoint(cfg, tmp_path / 'untrained.pt'), scenes, tmp_path / 'untrained.json')
    run = tmp_path / 'run'
    assert main(['train', '--config', str(CONFIG), '--data', str(scenes), '--out', str(run), '--steps', str(STEPS),
                 '--no-progress']) == 0
    metrics, sub = _score(main, run / 'last.pt', scenes, tmp_path / 'trained.json')
    pts = logged_losses(run, 'vm_pts')
    print(f'vector-map e2e: mAP {metrics["mAP"]:.3f} (untrained {untrained["mAP"]:.3f}), AP_ped {metrics["AP_ped"]:.3f}, '
          f'AP_div {metrics["AP_div"]:.3f}, AP_boun {metrics["AP_boun"]:.3f}; vm_pts {pts[0]:.3f} -> {pts[-1]:.3f}')
    assert metrics['frames'] == 4 and metrics['step'] == STEPS and metrics['split'] == 'train'
    assert pts[-1] * POINTS_FALL <= pts[0], pts
    assert metrics['mAP'] >= untrained['mAP'] + MAP_GAIN, (untrained, metrics)
    check_submission(sub, list(sub['results']), 'vectormap')


def test_streaming_trains_on_clips_and_evaluates_over_the_segment(scenes, tmp_path, pinned):  # noqa: F811
    from hgeo.cli import main
    from hgeo.data.vector_dataset import VectorMapDataset
    from hgeo.train.config import Config

    ds = VectorMapDataset(scenes, 'train', Config.load(CONFIG).data, num_points=20, clip=2, with_images=False)
    assert [ds.clip_indices(i) for i in range(4)] == [[0, 1], [0, 1], [1, 2], [2, 3]]
    from hgeo.train.run_log import logged as logged_losses

    run = tmp_path / 'run'
    assert main(['train', '--config', str(CONFIG), '--set', 'model.vectormap.streaming=true', '--data', str(scenes),
                 '--out', str(run), '--steps', '30', '--no-progress']) == 0
    pts = logged_losses(run, 'vm_pts')
    assert pts[-1] < pts[0], pts
    metrics, sub = _score(main, run / 'last.pt', scenes, tmp_path / 'stream.json')
    assert metrics['frames'] == 4 and len(sub['results']) == 4 and 0.0 <= metrics['mAP'] <= 1.0

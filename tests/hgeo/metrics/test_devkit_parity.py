"""Parity with the official devkit (`hgeo.metrics.devkit_parity`) on random and hand-made cases.

Needs the devkit's own interpreter, `.venv-devkit/bin/python` (build it with `make devkit`);
skipped where it is missing (`make test` builds it where a Python 3.8 is found).
"""

import os
import pickle

import numpy as np
import pytest

from hgeo.metrics import devkit_parity as parity
from hgeo.metrics.parity_cases import SUBMISSION_META, random_cases

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__)))))
DEVKIT_PYTHON = os.path.join(ROOT, '.venv-devkit', 'bin', 'python')

pytestmark = pytest.mark.skipif(
    not os.path.exists(DEVKIT_PYTHON),
    reason=f'official devkit interpreter {DEVKIT_PYTHON} not found (build it with `make devkit`)')


def test_random_cases_match_the_devkit(tmp_path):
    scored = parity.score_cases(random_cases(first_seed=1000, count=12), DEVKIT_PYTHON, str(tmp_path), 2)
    assert len(scored) == 24 and not [e for s in scored for e in s.errors]
    assert all(s.compared() is not None for s in scored)
    worst = parity.worst_differences(scored)
    assert set(worst) == set(parity.CENTERLINE_KEYS) | set(parity.LANESEG_KEYS)
    assert parity.parity_ok(scored, 1e-6), worst


def _devkit_metrics(tmp_path, benchmark, gt, sub) -> dict:
    gp, pp = tmp_path / 'gt.pkl', tmp_path / 'pred.pkl'
    gp.write_bytes(pickle.dumps(gt))
    pp.write_bytes(pickle.dumps(sub))
    dev = parity.run_devkit(DEVKIT_PYTHON, [parity.DevkitJob('scene', benchmark, str(gp), str(pp))], str(tmp_path))
    assert 'metrics' in dev['scene'], dev['scene']
    return dev['scene']['metrics']


def _tokens(frame):
    return {('val', '0', '0'): frame}


def test_regression_scenes_match_the_devkit(tmp_path):
    """The hand-made scenes of test_devkit_arithmetic.py, scored by the devkit itself."""
    f32 = np.float32
    lane = np.stack([np.linspace(55, 65, 11), np.full(11, 0.1), np.full(11, 0.3)], 1).astype(f32)
    near = lane[0]
    r_devkit = 1 - 5e-3 * float(f32(np.sqrt(np.sum(near.astype(np.float64) ** 2))))
    r_float32 = 1 - 5e-3 * float(np.sqrt(np.sum(near * near)))
    shift = (1 / r_devkit + 1 / r_float32) / 2
    te = {'id': 't0', 'category': 1, 'attribute': 0, 'points': f32([[0, 0], [1.1, 1]])}
    gt = _tokens({'annotation': {
        'lane_centerline': [{'id': 'l0', 'points': lane, 'is_intersection_or_connector': False}],
        'traffic_element': [te], 'topology_lclc': np.zeros((1, 1), np.int8),
        'topology_lcte': np.zeros((1, 1), np.int8)}})
    sub = dict(SUBMISSION_META, results=_tokens({'predictions': {
        'lane_centerline': [{'id': 'p0', 'points': lane.astype(np.float64) + [0, shift, 0], 'confidence': 0.9}],
        'traffic_element': [dict(te, id='p1', points=f32([[0.66, 0], [1.76, 1]]), confidence=0.9)],
        'topology_lclc': np.zeros((1, 1)), 'topology_lcte': np.zeros((1, 1))}}))
    metrics = _devkit_metrics(tmp_path, 'centerline', gt, sub)
    assert metrics['DET_l'] == pytest.approx(2 / 3)
    assert metrics['DET_t'] == pytest.approx(1.0)
    ours = parity.ours('centerline', gt, sub)
    for key, value in metrics.items():
        assert ours[key] == pytest.approx(value, abs=1e-6), key


def test_out_of_range_attribute_and_category_are_accepted_like_the_devkit(tmp_path):
    """check_results checks neither value: attribute 99 is in no attribute class (no DET_t
    false positive), but still matches for TOP_lt, which ignores attributes."""
    f32 = np.float32
    lane = np.stack([np.linspace(0, 20, 11), np.zeros(11), np.zeros(11)], 1).astype(f32)
    te = {'id': 't0', 'category': 1, 'attribute': 1, 'points': f32([[0, 0], [50, 40]])}
    gt = _tokens({'annotation': {
        'lane_centerline': [{'id': 'l0', 'points': lane, 'is_intersection_or_connector': False}],
        'traffic_element': [te], 'topology_lclc': np.zeros((1, 1), np.int8),
        'topology_lcte': np.ones((1, 1), np.int8)}})
    sub = dict(SUBMISSION_META, results=_tokens({'predictions': {
        'lane_centerline': [{'id': 'p0', 'points': lane.astype(np.float64), 'confidence': 0.9}],
        'traffic_element': [dict(te, id='p1', attribute=99, category=7, confidence=0.9)],
        'topology_lclc': np.zeros((1, 1)), 'topology_lcte': np.full((1, 1), 0.9)}}))
    metrics = _devkit_metrics(tmp_path, 'centerline', gt, sub)
    assert metrics['DET_t'] == pytest.approx(12 / 13) and metrics['TOP_lt'] == pytest.approx(1.0)
    ours = parity.ours('centerline', gt, sub)
    for key, value in metrics.items():
        assert ours[key] == pytest.approx(value, abs=1e-6), key


def test_a_lane_segment_model_submission_is_accepted_by_the_devkit(tmp_path):
    """`hgeo eval --benchmark lanesegment`'s submission of a small lane-segment model on a tiny GT set
    (its first queries set to the GT, 0.3 m off, the others untrained): the devkit scores it, and the
    same as `hgeo.metrics`."""
    import torch

    from hgeo.data.segments import segment_targets
    from hgeo.models.config import tiny_config
    from hgeo.models.lanesegment import SegmentModel
    from hgeo.train.segment_submission import to_segment_submission
    from tests.hgeo.models.segment_fixtures import fake_segment_batch
    from tests.hgeo.train.test_segment_submission import gt_frames

    torch.manual_seed(0)
    batch = fake_segment_batch()
    with torch.no_grad():
        out = SegmentModel(tiny_config(task='lanesegment', decoder='refine', num_points=10)).eval()(batch)
    gt = {('val', t[1], t[2]): f for t, f in gt_frames(batch.tokens).items()}
    for b, frame in enumerate(gt.values()):
        tg = segment_targets(frame['annotation'], 8)
        n = len(tg['segments'])
        out['segment_points'][b, :n] = torch.from_numpy(tg['segments']) + torch.tensor([0.0, 0.3, 0.0])
        out['segment_logits'][b, torch.arange(n), torch.from_numpy(tg['segment_labels'])] = 4.0
        out['topology_lsls'][b, 0, 1] = 4.0
    results = {('val', t[1], t[2]): r for t, r in to_segment_submission(out, batch).items()}
    sub = dict(SUBMISSION_META, results=results)
    metrics = _devkit_metrics(tmp_path, 'lanesegment', gt, sub)
    ours = parity.ours('lanesegment', gt, sub)
    assert metrics['AP_ls'] > 0 and metrics['AP_ped'] > 0 and metrics['TOP_lsls'] > 0, metrics
    for key, value in metrics.items():
        assert ours[key] == pytest.approx(value, abs=1e-6), key

import numpy as np
import pytest
import torch

from hgeo.data import collate
from hgeo.metrics import check_submission, evaluate_centerline
from hgeo.train.submission import submission, to_submission

from .standin import StandInModel, sample


def _outputs_and_batch():
    torch.manual_seed(0)
    batch = collate([sample(0), sample(1)])
    return StandInModel().eval()(batch), batch


def test_to_submission_passes_check_submission():
    outputs, batch = _outputs_and_batch()
    results = to_submission(outputs, batch)
    sub = submission(results)
    frames = check_submission(sub, batch.tokens)
    for token in batch.tokens:
        preds = results[token]['predictions']
        assert len(preds['lane_centerline']) == 4 and len(preds['traffic_element']) == 2
        assert all(lane['points'].shape == (11, 3) for lane in preds['lane_centerline'])
        ids = [x['id'] for x in preds['lane_centerline'] + preds['traffic_element']]
        assert len(set(ids)) == len(ids)
        ll = preds['topology_lclc']
        assert ll.shape == (4, 4) and ((ll > 0) & (ll < 1)).all()
        assert preds['topology_lcte'].shape == (4, 2)
        assert frames[token]['te_boxes'].shape == (2, 2, 2)


def test_te_boxes_are_original_image_pixels():
    outputs, batch = _outputs_and_batch()
    outputs['te_boxes'][:] = torch.tensor([0.5, 0.25, 0.1, 0.2])
    te = to_submission(outputs, batch)[batch.tokens[0]]['predictions']['traffic_element'][0]
    # image_hw = (900, 1600): cx 800, cy 225, w 160, h 180
    np.testing.assert_allclose(te['points'], [[720, 135], [880, 315]], rtol=1e-5)
    assert 0 <= te['attribute'] <= 12 and 0 < te['confidence'] < 1


def test_score_threshold_drops_items_and_topology_rows():
    outputs, batch = _outputs_and_batch()
    outputs['lane_logits'][:] = -5.0
    outputs['lane_logits'][:, 1] = 5.0
    outputs['te_logits'][:] = 0.0
    outputs['te_logits'][..., 13] = 10.0  # no-object wins: attribute confidences are tiny
    results = to_submission(outputs, batch, score_threshold=0.5)
    preds = results[batch.tokens[0]]['predictions']
    assert len(preds['lane_centerline']) == 1 and preds['traffic_element'] == []
    assert preds['topology_lclc'].shape == (1, 1) and preds['topology_lcte'].shape == (1, 0)
    check_submission(submission(results), batch.tokens)


def test_gt_as_prediction_scores_perfect_lanes():
    outputs, batch = _outputs_and_batch()
    # put the GT lanes into the first queries with high confidence
    outputs['lane_points'][:, :3] = batch.lanes[:, :3]
    outputs['lane_logits'][:] = -8.0
    outputs['lane_logits'][:, :3] = 8.0
    results = to_submission(outputs, batch, score_threshold=0.5)
    gt = {}
    for b, token in enumerate(batch.tokens):
        n = 3
        gt[token] = {'annotation': {
            'lane_centerline': [{'id': i, 'points': batch.lanes[b, i].numpy()} for i in range(n)],
            'traffic_element': [], 'topology_lclc': np.zeros((n, n), np.int8),
            'topology_lcte': np.zeros((n, 0), np.int8)}}
    m = evaluate_centerline(gt, submission(results), split=None)
    assert m['DET_l'] == pytest.approx(1.0)

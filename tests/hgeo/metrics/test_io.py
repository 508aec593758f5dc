import json
import pickle

import numpy as np
import pytest

from hgeo.metrics import GroundTruthError, evaluate_centerline, load_ground_truth


def write_dataset(root, points):
    info = root / 'val' / 'seg1' / 'info'
    info.mkdir(parents=True)
    frame = {'annotation': {
        'lane_centerline': [{'id': '0', 'points': points.tolist(), 'is_intersection_or_connector': False}],
        'traffic_element': [], 'topology_lclc': [[0]], 'topology_lcte': [[]]}}
    (info / '315.json').write_text(json.dumps(frame))
    (root / 'data_dict_subset_B.json').write_text(json.dumps({'val': {'seg1': ['315.json']}}))


def test_directory_subsamples_centerlines(tmp_path):
    pts = np.stack([np.linspace(0, 20, 201), np.zeros(201), np.zeros(201)], 1)
    write_dataset(tmp_path, pts)
    gt = load_ground_truth(tmp_path)
    lane = gt[('val', 'seg1', '315')]['annotation']['lane_centerline'][0]['points']
    assert lane.shape == (11, 3) and lane.dtype == np.float32
    assert load_ground_truth(tmp_path, point_interval=1)[('val', 'seg1', '315')][
        'annotation']['lane_centerline'][0]['points'].shape == (201, 3)


def test_pickle_gt_and_pred_paths(tmp_path, build):
    gt = {('val', 's', '1'): build.gt_frame([build.straight(0, 20, 0)])}
    (tmp_path / 'gt.pkl').write_bytes(pickle.dumps(gt))
    (tmp_path / 'pred.pkl').write_bytes(pickle.dumps(build.copy_as_prediction(gt)))
    assert evaluate_centerline(str(tmp_path / 'gt.pkl'), tmp_path / 'pred.pkl')['DET_l'] == 1.0


def test_bad_gt_sources(tmp_path):
    with pytest.raises(GroundTruthError, match='not found'):
        load_ground_truth(tmp_path / 'missing.pkl')
    (tmp_path / 'junk.pkl').write_bytes(b'not a pickle')
    with pytest.raises(GroundTruthError, match='cannot read'):
        load_ground_truth(tmp_path / 'junk.pkl')
    with pytest.raises(GroundTruthError, match='data_dict'):
        load_ground_truth(tmp_path)


def test_malformed_gt_frame_is_named(build):
    gt = {('val', 's', '1'): {'annotation': {'lane_centerline': [], 'traffic_element': [{'points': 1}],
                                             'topology_lclc': [], 'topology_lcte': []}}}
    with pytest.raises(GroundTruthError, match="'val', 's', '1'"):
        evaluate_centerline(gt, {'results': {('val', 's', '1'): build.pred_frame([])}})


def test_split_filter_on_a_dict_and_submission_split(build):
    from hgeo.metrics.io import load_pair, submission_split
    frame = build.gt_frame([build.straight(0, 20, 0)])
    gt = {('train', 's', '1'): frame, ('val', 's', '1'): frame, ('val', 's', '2'): frame}
    assert list(load_ground_truth(gt, split='val')) == [('val', 's', '1'), ('val', 's', '2')]
    assert load_ground_truth(gt) is gt
    with pytest.raises(GroundTruthError, match="no frame of split 'test'"):
        load_ground_truth(gt, split='test')
    val = build.copy_as_prediction({t: f for t, f in gt.items() if t[0] == 'val'})
    assert submission_split(val) == 'val'
    assert submission_split(build.copy_as_prediction(gt)) is None
    assert submission_split({'results': {'tok': {}}}) is None
    assert len(load_pair(gt, val, 'centerline')[0]) == 2
    assert len(load_pair(gt, val, 'centerline', split=None)[0]) == 3
    assert evaluate_centerline(gt, val)['DET_l'] == 1.0

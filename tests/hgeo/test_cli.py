import json
import pickle

import numpy as np

from hgeo.cli import main


def frame(lanes):
    n = len(lanes)
    return {'annotation': {
        'lane_centerline': [{'id': str(i), 'points': p} for i, p in enumerate(lanes)],
        'traffic_element': [], 'topology_lclc': np.zeros((n, n), np.int8), 'topology_lcte': np.zeros((n, 0), np.int8)}}


def write(tmp_path, shift=0.0, lanes_key='lane_centerline'):
    lane = np.stack([np.linspace(0, 20, 11), np.zeros(11), np.zeros(11)], 1).astype(np.float32)
    token = ('val', 's', '1')
    (tmp_path / 'gt.pkl').write_bytes(pickle.dumps({token: frame([lane])}))
    preds = {lanes_key: [{'id': 0, 'points': lane + [0, shift, 0], 'confidence': 0.9}],
             'traffic_element': [], 'topology_lclc': np.zeros((1, 1)), 'topology_lcte': np.zeros((1, 0))}
    (tmp_path / 'pred.pkl').write_bytes(pickle.dumps({'method': 't', 'results': {token: {'predictions': preds}}}))


def test_score_prints_table_and_writes_json(tmp_path, capsys):
    write(tmp_path, shift=1.5)
    out = tmp_path / 'm.json'
    rc = main(['score', '--gt', str(tmp_path / 'gt.pkl'), '--pred', str(tmp_path / 'pred.pkl'), '--out', str(out)])
    assert rc == 0
    metrics = json.loads(out.read_text())
    assert set(metrics) == {'DET_l', 'DET_t', 'TOP_ll', 'TOP_lt', 'OLS'}
    assert abs(metrics['DET_l'] - 2 / 3) < 1e-6
    assert 'DET_l' in capsys.readouterr().out


def test_malformed_submission_exits_2_with_one_line(tmp_path, capsys):
    write(tmp_path, lanes_key='lanes')
    rc = main(['score', '--gt', str(tmp_path / 'gt.pkl'), '--pred', str(tmp_path / 'pred.pkl')])
    err = capsys.readouterr().err
    assert rc == 2
    assert err.count('\n') == 1 and "('val', 's', '1')" in err and 'lane_centerline' in err
    assert 'Traceback' not in err


def test_missing_file_exits_2(tmp_path, capsys):
    rc = main(['score', '--gt', str(tmp_path / 'nope.pkl'), '--pred', str(tmp_path / 'nope2.pkl')])
    assert rc == 2 and 'not found' in capsys.readouterr().err

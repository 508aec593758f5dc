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


def write_two_splits(root):
    """A dataset folder holding train and val (as `make demo` writes): centerline and lane-segment GT."""
    xs = np.linspace(0, 20, 201)
    index = {}
    for split, segs in (('train', ('00000', '00001')), ('val', ('00000',))):
        index[split] = {}
        for seg in segs:
            info = root / split / seg / 'info'
            info.mkdir(parents=True)
            index[split][seg] = []
            for ts in ('100', '200'):
                y = float(len(index[split][seg]))
                pts = np.stack([xs, np.full(201, y), np.zeros(201)], 1)
                cl = {'annotation': {
                    'lane_centerline': [{'id': '0', 'points': pts.tolist(), 'is_intersection_or_connector': False}],
                    'traffic_element': [], 'topology_lclc': [[0]], 'topology_lcte': [[]]}}
                ten = pts[::20]
                ls = {'annotation': {
                    'lane_segment': [{'id': '0', 'centerline': ten.tolist(), 'left_laneline': (ten + [0, 1.6, 0]).tolist(),
                                      'right_laneline': (ten - [0, 1.6, 0]).tolist(), 'left_laneline_type': 2,
                                      'right_laneline_type': 1, 'is_intersection_or_connector': False}],
                    'area': [], 'traffic_element': [], 'topology_lsls': [[0]], 'topology_lste': [[]]}}
                (info / f'{ts}.json').write_text(json.dumps(cl))
                (info / f'{ts}-ls.json').write_text(json.dumps(ls))
                index[split][seg].append(f'{ts}.json')
    (root / 'data_dict_subset_B.json').write_text(json.dumps(index))


def test_score_directory_with_train_and_val_uses_the_submission_split(tmp_path, capsys):
    from hgeo.metrics.oracle import oracle_submission
    write_two_splits(tmp_path)
    for bench in ('centerline', 'lanesegment'):
        val = oracle_submission(tmp_path, bench, split='val')
        assert {t[0] for t in val['results']} == {'val'} and len(val['results']) == 2
        (tmp_path / 'val.pkl').write_bytes(pickle.dumps(val))
        out = tmp_path / 'm.json'
        args = ['score', '--gt', str(tmp_path), '--pred', str(tmp_path / 'val.pkl'), '--benchmark', bench]
        assert main(args + ['--out', str(out)]) == 0  # default --split auto: the submission's split
        metrics = json.loads(out.read_text())
        key = 'DET_l' if bench == 'centerline' else 'AP_ls'
        assert abs(metrics[key] - 1) < 1e-6 and abs(metrics['TOP_ll' if bench == 'centerline' else 'TOP_lsls'] - 1) < 1e-6
        assert main(args + ['--split', 'val']) == 0
        capsys.readouterr()
        assert main(args + ['--split', 'all']) == 2  # every split: the train frames are missing
        assert "4 GT token(s) missing, e.g. ('train'" in capsys.readouterr().err
        assert main(args + ['--split', 'test']) == 2
        assert "split 'test' not in" in capsys.readouterr().err
    both = oracle_submission(tmp_path, 'centerline')  # mixed tokens: auto scores every split
    assert len(both['results']) == 6
    (tmp_path / 'both.pkl').write_bytes(pickle.dumps(both))
    assert main(['score', '--gt', str(tmp_path), '--pred', str(tmp_path / 'both.pkl')]) == 0

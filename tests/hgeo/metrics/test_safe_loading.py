"""Untrusted submissions and GT: devkit-written pickles score, hostile ones run nothing, huge ones are refused."""

import json
import os
import pickle
import subprocess
from pathlib import Path

import numpy as np
import pytest

from hgeo.cli import main
from hgeo.metrics import SubmissionError, check_submission, evaluate_centerline
from hgeo.metrics.limits import LIMITS, exceeds

TOKEN = ('val', '00000', '315967376899927209')


class RunsCommand:
    def __init__(self, command):
        self.command = command

    def __reduce__(self):
        return os.system, (self.command,)


def lane(y, n=11):
    return np.stack([np.linspace(2, 30, n), np.full(n, y), np.zeros(n)], 1).astype(np.float32)


def devkit_gt():
    """A collection as the devkit's collector writes it (numpy arrays in their official dtypes)."""
    lanes = [lane(0.0), lane(3.5)]
    return {TOKEN: {
        'version': 'v2.1', 'segment_id': TOKEN[1], 'timestamp': TOKEN[2],
        'meta_data': {'source': 'sim', 'source_id': 's'},
        'pose': {'rotation': np.eye(3), 'translation': np.zeros(3)},
        'sensor': {'CAM_FRONT': {'image_path': 'val/00000/image/CAM_FRONT/315967376899927209.jpg',
                                 'extrinsic': {'rotation': np.eye(3), 'translation': np.zeros(3)},
                                 'intrinsic': {'K': np.eye(3), 'distortion': np.zeros(5)}}},
        'annotation': {
            'lane_centerline': [{'id': str(10 + i), 'points': p, 'is_intersection_or_connector': False}
                                for i, p in enumerate(lanes)],
            'traffic_element': [{'id': '20', 'category': 1, 'attribute': 2,
                                 'points': np.array([[10, 10], [40, 50]], np.float32)}],
            'topology_lclc': np.array([[0, 1], [0, 0]], np.int8),
            'topology_lcte': np.array([[1], [0]], np.int8),
        }}}


def devkit_submission(gt, shift=0.0):
    """The official submission format: float32 points, float32 topology, Python float confidences."""
    ann = gt[TOKEN]['annotation']
    return {'method': 'm', 'authors': ['a'], 'e-mail': 'e', 'institution / company': 'i', 'country / region': 'DE',
            'results': {TOKEN: {'predictions': {
                'lane_centerline': [{'id': i, 'points': x['points'] + np.float32([0, shift, 0]), 'confidence': 0.9}
                                    for i, x in enumerate(ann['lane_centerline'])],
                'traffic_element': [{'id': 100, 'attribute': 2, 'points': ann['traffic_element'][0]['points'],
                                     'confidence': 0.8}],
                'topology_lclc': ann['topology_lclc'].astype(np.float32),
                'topology_lcte': ann['topology_lcte'].astype(np.float32)}}}}


def _dump(path, obj, protocol=None, numpy1=False):
    """``pickle.dump`` as the devkit calls it (default protocol); ``numpy1`` names numpy.core like numpy 1.23."""
    if numpy1:
        data = pickle.dumps(obj, 2).replace(b'numpy._core.', b'numpy.core.')
    else:
        data = pickle.dumps(obj) if protocol is None else pickle.dumps(obj, protocol)
    path.write_bytes(data)
    return path


@pytest.mark.parametrize('numpy1', [False, True])
def test_devkit_written_pickles_score(tmp_path, numpy1):
    gt = _dump(tmp_path / 'gt.pkl', devkit_gt(), numpy1=numpy1)
    same = _dump(tmp_path / 'same.pkl', devkit_submission(devkit_gt()), numpy1=numpy1)
    shifted = _dump(tmp_path / 'shifted.pkl', devkit_submission(devkit_gt(), 1.5), numpy1=numpy1)
    assert all(v == 1.0 for v in evaluate_centerline(gt, same).values())
    # the reference result: a 1.5 m shift passes the 2 m and 3 m thresholds only
    assert evaluate_centerline(gt, shifted)['DET_l'] == pytest.approx(2 / 3, abs=1e-6)


def _score_one_line(argv, capsys, *needles):
    rc = main(argv)
    err = capsys.readouterr().err
    assert rc == 2 and err.count('\n') == 1 and err.startswith('hgeo score: ') and 'Traceback' not in err, err
    for needle in needles:
        assert needle in err, err
    return err


@pytest.mark.parametrize('hostile', ['pred', 'gt'])
def test_a_hostile_pickle_runs_nothing(tmp_path, capsys, hostile):
    marker = tmp_path / 'marker'
    gt = _dump(tmp_path / 'gt.pkl', devkit_gt())
    pred = _dump(tmp_path / 'pred.pkl', devkit_submission(devkit_gt()))
    evil = {'method': 'm', 'results': {TOKEN: RunsCommand(f'touch {marker}')}}
    _dump(tmp_path / f'{hostile}.pkl', evil if hostile == 'pred' else {TOKEN: RunsCommand(f'touch {marker}')})
    out = tmp_path / 'm.json'
    _score_one_line(['score', '--gt', str(gt), '--pred', str(pred), '--out', str(out)], capsys,
                    f'refused to load {"prediction" if hostile == "pred" else "GT"} pickle {tmp_path / hostile}.pkl',
                    "refused global '", "system'")
    assert not marker.exists() and not out.exists()


def test_a_traversing_segment_id_is_refused(tmp_path, capsys):
    root = tmp_path / 'data'
    root.mkdir()
    outside = tmp_path / 'elsewhere' / 'info'  # a real frame outside the root, which the data_dict points to
    outside.mkdir(parents=True)
    frame = devkit_gt()[TOKEN]
    ann = frame['annotation']
    ann['lane_centerline'] = [dict(x, points=np.repeat(x['points'], 20, 0)[:201].tolist())
                              for x in ann['lane_centerline']]
    for te in ann['traffic_element']:
        te['points'] = te['points'].tolist()
    ann['topology_lclc'], ann['topology_lcte'] = ann['topology_lclc'].tolist(), ann['topology_lcte'].tolist()
    (outside / f'{TOKEN[2]}.json').write_text(json.dumps({'annotation': ann}))
    (root / 'data_dict_subset_B.json').write_text(json.dumps({'val': {'../elsewhere': [f'{TOKEN[2]}.json']}}))
    token = ('val', '../elsewhere', TOKEN[2])
    sub = devkit_submission(devkit_gt())
    sub['results'] = {token: sub['results'][TOKEN]}
    pred = _dump(tmp_path / 'pred.pkl', sub)
    out = tmp_path / 'm.json'
    _score_one_line(['score', '--gt', str(root), '--pred', str(pred), '--out', str(out)], capsys,
                    "segment id '../elsewhere' is not a plain name", 'data_dict_subset_B.json')
    assert not out.exists()


def test_a_million_lanes_or_a_huge_matrix_is_refused(tmp_path, capsys):
    """Refused before any conversion (10^10 values would take minutes and gigabytes); how fast:
    benchmarks/safe_loading.py."""
    gt = _dump(tmp_path / 'gt.pkl', devkit_gt())
    sub = devkit_submission(devkit_gt())
    preds = sub['results'][TOKEN]['predictions']
    one = preds['lane_centerline'][0]
    many = dict(sub, results={TOKEN: {'predictions': dict(preds, lane_centerline=[one] * 10 ** 6)}})
    row = [0.0] * 10 ** 5
    huge = dict(sub, results={TOKEN: {'predictions': dict(preds, topology_lclc=[row] * 10 ** 5)}})
    for name, obj, needle in (('many', many, '1,000,000 instances, more than the limit of 1,000'),
                              ('huge', huge, 'topology_lclc: expected shape (2, 2), got more values than that')):
        path = _dump(tmp_path / f'{name}.pkl', obj)
        assert path.stat().st_size < 5 * 10 ** 6  # shared objects: a small file that would expand enormously
        _score_one_line(['score', '--gt', str(gt), '--pred', str(path)], capsys, 'malformed submission', needle)


def test_a_file_over_the_size_limit_is_refused_before_it_is_read(tmp_path, capsys, monkeypatch):
    from hgeo.metrics import io

    gt = _dump(tmp_path / 'gt.pkl', devkit_gt())
    pred = _dump(tmp_path / 'pred.pkl', devkit_submission(devkit_gt()))
    size = pred.stat().st_size
    monkeypatch.setattr(io, 'LIMITS', LIMITS.__class__(max_file_bytes=size - 1))
    _score_one_line(['score', '--gt', str(gt), '--pred', str(pred)], capsys,
                    f'prediction pickle {pred} is {size:,} bytes, more than the limit of {size - 1:,}')


def test_the_value_budget_bounds_what_shared_objects_expand_to(tmp_path):
    gt = devkit_gt()
    sub = devkit_submission(gt)
    assert len(check_submission(sub, list(gt), max_values=100)) == 1  # the frame holds 81 numbers
    with pytest.raises(SubmissionError, match=r"results/\('val'.*more than 50 numbers"):
        check_submission(sub, list(gt), max_values=50)
    path = _dump(tmp_path / 'pred.pkl', sub)
    assert LIMITS.value_budget(sub) is None
    assert LIMITS.value_budget(path) == max(LIMITS.min_values, LIMITS.values_per_byte * path.stat().st_size)


def test_exceeds_counts_nested_items_up_to_the_limit():
    """10^10 shared values answer at once (how fast: benchmarks/safe_loading.py)."""
    row = [0.0] * 10 ** 5
    assert exceeds([row] * 10 ** 5, 10 ** 4)
    assert not exceeds([[1, 2, 3]] * 10, 40) and exceeds([[1, 2, 3]] * 10, 39)
    assert exceeds(np.zeros((3, 4)), 11) and not exceeds(np.zeros((3, 4)), 12)


@pytest.mark.parametrize('as_array', [True, False])
def test_a_polyline_over_the_point_limit_is_refused(as_array):
    gt = devkit_gt()
    sub = devkit_submission(gt)
    long = np.zeros((LIMITS.max_points + 1, 3), np.float32)
    sub['results'][TOKEN]['predictions']['lane_centerline'][1]['points'] = long if as_array else long.tolist()
    with pytest.raises(SubmissionError, match=r'lane_centerline\[1\]\.points: .*1,?000'):
        check_submission(sub, list(gt))


DEVKIT_PYTHON = Path(__file__).resolve().parents[3] / '.venv-devkit' / 'bin' / 'python'

DEVKIT_WRITE = """
import json, pickle, sys
import numpy as np
from openlanev2.centerline.preprocessing import collect
root = sys.argv[1]
collect(root, json.load(open(root + '/data_dict_subset_B.json')), 'devkit_val', point_interval=20)
gt = pickle.load(open(root + '/devkit_val.pkl', 'rb'))
results = {}
for token, frame in gt.items():
    ann = frame['annotation']
    results[token] = {'predictions': {
        'lane_centerline': [dict(id=i, points=x['points'], confidence=1.0 - 0.01 * i)
                            for i, x in enumerate(ann['lane_centerline'])],
        'traffic_element': [dict(id=1000 + i, attribute=x['attribute'], points=x['points'], confidence=0.9)
                            for i, x in enumerate(ann['traffic_element'])],
        'topology_lclc': ann['topology_lclc'].astype(np.float32),
        'topology_lcte': ann['topology_lcte'].astype(np.float32)}}
with open(root + '/devkit_submission.pkl', 'wb') as f:
    pickle.dump({'method': 'copy', 'results': results}, f)
"""


@pytest.mark.skipif(not DEVKIT_PYTHON.exists(), reason=f'official devkit interpreter {DEVKIT_PYTHON} not found '
                                                       '(build it with `make devkit`)')
def test_pickles_the_devkit_itself_writes_score(tmp_path, capsys):
    """The devkit (numpy 1.23, its own collector and pickle.dump) writes the GT and a copy-of-GT submission."""
    pytest.importorskip('libsumo')
    from simdata.generate import GenerateJob, generate

    root = tmp_path / 'data'
    generate(GenerateJob(scene='tiny', out=root, split='val', frames=2, segments=1, seed=3, render=False),
             progress=False)
    subprocess.run([str(DEVKIT_PYTHON), '-c', DEVKIT_WRITE, str(root)], check=True, capture_output=True,
                   cwd=tmp_path, timeout=300)
    gt, pred = root / 'devkit_val.pkl', root / 'devkit_submission.pkl'
    assert b'numpy.core.multiarray' in gt.read_bytes()  # written by numpy 1.x
    out = tmp_path / 'm.json'
    assert main(['score', '--gt', str(gt), '--pred', str(pred), '--out', str(out)]) == 0
    assert all(v == 1.0 for v in json.loads(out.read_text()).values())
    capsys.readouterr()

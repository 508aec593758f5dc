import numpy as np
import pytest

from hgeo.metrics import evaluate_lanesegment

T = ('val', 'seg', '1')


def line(y, x0=0.0, x1=10.0, n=10):
    xs = np.linspace(x0, x1, n)
    return np.stack([xs, np.full(n, y), np.zeros(n)], 1).astype(np.float32)


def segment(y, left_type=1, right_type=2):
    return {'centerline': line(y), 'left_laneline': line(y + 1.75), 'right_laneline': line(y - 1.75),
            'left_laneline_type': left_type, 'right_laneline_type': right_type,
            'is_intersection_or_connector': False}


def ped(x):
    pts = np.array([[x, -2, 0], [x + 3, -2, 0], [x + 3, 2, 0], [x, 2, 0], [x, -2, 0]], np.float32)
    return {'category': 1, 'points': pts}


def gt_frame(segs, areas, lsls=None):
    n = len(segs)
    return {'annotation': {
        'lane_segment': [dict(s, id=str(i)) for i, s in enumerate(segs)],
        'area': [dict(a, id=f'a{i}') for i, a in enumerate(areas)],
        'traffic_element': [],
        'topology_lsls': np.zeros((n, n), np.int8) if lsls is None else np.asarray(lsls, np.int8),
        'topology_lste': np.zeros((n, 0), np.int8)}}


def pred_frame(segs, areas, lsls=None, conf=0.9):
    n = len(segs)
    return {'predictions': {
        'lane_segment': [dict(s, id=i, confidence=conf) for i, s in enumerate(segs)],
        'area': [dict(a, id=100 + i, confidence=conf) for i, a in enumerate(areas)],
        'traffic_element': [],
        'topology_lsls': np.zeros((n, n)) if lsls is None else np.asarray(lsls, float),
        'topology_lste': np.zeros((n, 0))}}


def score(gt, pred):
    return evaluate_lanesegment({T: gt}, {'method': 'm', 'results': {T: pred}})


def shifted(s, dy, keys=('centerline', 'left_laneline', 'right_laneline')):
    return {k: (v + np.float32([0, dy, 0]) if k in keys else v) for k, v in s.items()}


def test_perfect_prediction(build):
    segs = [segment(0), segment(3.5)]
    topo = [[0, 1], [0, 0]]
    out = score(gt_frame(segs, [ped(20)], topo), pred_frame(segs, [ped(20)], np.array(topo) * 0.9))
    assert out == pytest.approx({'AP_ls': 1, 'AP_ped': 1, 'mAP': 1, 'TOP_lsls': 1, 'DET_a': 1,
                             'DET_t': 1, 'TOP_lste': 0, 'UniScore': 0.8})
    # UniScore = mean(1, 1, DET_t=1, 1, sqrt(TOP_lt=0)) = 0.8: no traffic elements, so TOP_lt is 0


def test_all_lines_shifted_1_5_m():
    s = segment(0)
    out = score(gt_frame([s], []), pred_frame([shifted(s, 1.5)], []))
    assert out['AP_ls'] == pytest.approx(1 / 3, abs=1e-6)  # distance 0.5 * 4.5 = 2.25 passes 3 m only


def test_devkit_lossy_prefilter_is_reproduced():
    # centerline 3.2 m off (its Chamfer >= 3 masks the pair), lanelines exact:
    # the true distance 0.5 * 3.2 = 1.6 would match at 2 and 3 m, the devkit scores 0.
    s = segment(0)
    out = score(gt_frame([s], []), pred_frame([shifted(s, 3.2, keys=('centerline',))], []))
    assert out['AP_ls'] == 0.0


def test_area_ap_and_missing_category():
    out = score(gt_frame([], [ped(20)]), pred_frame([], [ped(20.8)]))
    # Chamfer of a 0.8 m shift is below 1.0 and 1.5 but not 0.5; boundary class absent -> 1
    assert out['AP_ped'] == pytest.approx(2 / 3, abs=1e-6)
    assert out['DET_a'] == pytest.approx((2 / 3 + 1) / 2, abs=1e-6)
    assert out['AP_ls'] == 1.0 and out['mAP'] == pytest.approx((1 + 2 / 3) / 2, abs=1e-6)

import numpy as np
import pytest

from hgeo.metrics import SubmissionError, evaluate_vectormap
from hgeo.metrics.vectormap import resample

T = ('val', 'seg', '1')


def line(y, x0=0.0, x1=10.0, n=10):
    xs = np.linspace(x0, x1, n)
    return np.stack([xs, np.full(n, y), np.zeros(n)], 1).astype(np.float32)


def gt(segments, areas):
    n = len(segments)
    return {T: {'annotation': {
        'lane_segment': [{'id': str(i), 'centerline': c, 'left_laneline': left, 'right_laneline': right,
                          'left_laneline_type': lt, 'right_laneline_type': rt}
                         for i, (c, left, right, lt, rt) in enumerate(segments)],
        'area': [{'id': f'a{i}', 'category': c, 'points': p} for i, (c, p) in enumerate(areas)],
        'traffic_element': [], 'topology_lsls': np.zeros((n, n), np.int8),
        'topology_lste': np.zeros((n, 0), np.int8)}}}


def sub(vectors):
    return {'method': 'm', 'results': {T: {'predictions': {'vectors': [
        {'category': c, 'points': np.asarray(p), 'confidence': s} for c, p, s in vectors]}}}}


SQUARE = np.array([[20, -2, 0], [23, -2, 0], [23, 2, 0], [20, 2, 0], [20, -2, 0]], np.float32)
BOUND = line(-8, 0, 30)
# two segments sharing the laneline at y=1.75 (type 1); the outer lanelines have type 0
SEGS = [(line(0), line(1.75), line(-1.75), 1, 0), (line(3.5), line(5.25), line(1.75), 0, 1)]
AREAS = [(1, SQUARE), (2, BOUND)]


def test_perfect_prediction_and_dedup():
    vectors = [('divider', line(1.75), 0.9), ('ped_crossing', SQUARE, 0.8), ('boundary', BOUND, 0.7)]
    out = evaluate_vectormap(gt(SEGS, AREAS), sub(vectors))
    assert out == pytest.approx({'AP_ped': 1, 'AP_div': 1, 'AP_boun': 1, 'mAP': 1}, abs=1e-6)


def test_divider_shift_and_inclusive_threshold():
    vectors = [('divider', line(1.75 + 0.75), 0.9), ('ped_crossing', SQUARE, 0.8),
               ('boundary', BOUND + np.float32([0, 0.5, 0]), 0.7)]
    out = evaluate_vectormap(gt(SEGS, AREAS), sub(vectors))
    assert out['AP_div'] == pytest.approx(2 / 3, abs=1e-6)  # Chamfer 0.75: passes 1.0 and 1.5
    assert out['AP_boun'] == pytest.approx(1.0, abs=1e-6)  # Chamfer exactly 0.5 passes 0.5 (<=)
    assert out['mAP'] == pytest.approx((1 + 2 / 3 + 1) / 3, abs=1e-6)


def test_false_positive_ranked_first_uses_area_ap():
    vectors = [('divider', line(30), 0.95), ('divider', line(1.75), 0.9)]
    out = evaluate_vectormap(gt(SEGS, AREAS), sub(vectors))
    assert out['AP_div'] == pytest.approx(0.5, abs=1e-6)  # precision 1/2 over recall [0, 1]
    assert out['AP_ped'] == 0.0 and out['AP_boun'] == 0.0


def test_resample_by_arc_length():
    pts = resample(np.array([[0, 0, 5], [1, 0, 5], [1, 1, 5]]), 5)
    np.testing.assert_allclose(pts, [[0, 0], [0.5, 0], [1, 0], [1, 0.5], [1, 1]])


def test_bad_category_is_named():
    with pytest.raises(SubmissionError, match=r'vectors\[0\].category'):
        evaluate_vectormap(gt(SEGS, AREAS), sub([('lane', line(0), 0.9)]))

import numpy as np
import pytest

from hgeo.metrics.ap import ap_11point, ap_area, pooled_pr


def curve(tp, conf, num_gts):
    return pooled_pr([np.asarray(tp, np.float32)], [np.asarray(conf)], num_gts)


def test_no_gt_no_pred_is_one_and_no_gt_is_zero():
    assert ap_11point(pooled_pr([np.zeros(0, np.float32)], [np.zeros(0)], 0)) == 1
    assert ap_11point(curve([0, 0], [0.9, 0.5], 0)) == 0
    assert ap_11point(curve([], [], 3)) == 0


def test_eleven_point_hand_value():
    # ranks: TP, FP, TP with 2 GT -> recall .5,.5,1; precision 1,.5,.667
    ap = ap_11point(curve([1, 0, 1], [0.9, 0.8, 0.7], 2))
    assert ap == pytest.approx((6 * 1 + 5 * (2 / 3)) / 11, abs=1e-6)


def test_recall_point_compared_in_float32():
    # 7 of 10 GT found by the top predictions, then nothing: recall 0.7 must count for r=0.7
    tp = [1] * 7 + [0] * 3
    ap = ap_11point(curve(tp, np.linspace(1, 0.1, 10), 10))
    assert ap == pytest.approx(8 / 11, abs=1e-6)


def test_pooling_sorts_across_frames():
    c = pooled_pr([np.float32([1, 0]), np.float32([1])], [np.array([0.9, 0.1]), np.array([0.5])], 2)
    np.testing.assert_allclose(c[0], [0.5, 1.0, 1.0])
    np.testing.assert_allclose(c[1], [1.0, 1.0, 2 / 3], rtol=1e-6)


def test_area_ap_hand_value():
    # TP, FP, TP, 2 GT: envelope 1 on [0,.5], 2/3 on (.5,1]
    assert ap_area(curve([1, 0, 1], [0.9, 0.8, 0.7], 2)) == pytest.approx(0.5 + 0.5 * 2 / 3, abs=1e-6)
    assert ap_area(None) == 0


def test_shape_mismatch_raises():
    with pytest.raises(ValueError, match='shape'):
        pooled_pr([np.zeros(2, np.float32)], [np.zeros(3)], 1)

"""Regressions for differences from the official devkit found by benchmarks/devkit_parity.py.

Each test is pure (no devkit needed) and spells out the devkit's arithmetic by hand.
"""

import numpy as np
import pytest

from hgeo.metrics import evaluate_centerline, evaluate_lanesegment
from hgeo.metrics.distances import iou_distance_matrix
from hgeo.metrics.prefilter import relaxation_factors

F32 = np.float32


def score(gt, pred):
    token = ('val', '0', '0')
    return evaluate_centerline({token: gt}, {'method': 't', 'results': {token: pred}})


# --- 1. box IoU is float32 when the boxes are (numpy 1.23 scalar arithmetic) ---------------

GT_BOX = F32([[0, 0], [1.1, 1]])
PRED_BOX = F32([[0.66, 0], [1.76, 1]])  # shifted by 0.6 of the width: IoU 0.44 / 1.76 = 0.25 in reals


def devkit_iou_distance_by_hand():
    """iou_distance of the devkit on float32 boxes: every step a float32 scalar op, then 1 - ratio in float64."""
    inter = (F32(1.1) - F32(0.66)) * (F32(1) - F32(0))
    union = (F32(1.76) - F32(0.66)) * (F32(1) - F32(0)) + (F32(1.1) - F32(0)) * (F32(1) - F32(0)) - inter
    return 1 - float(F32(inter / union))


def test_float32_box_iou_follows_the_devkits_float32_steps():
    expected = devkit_iou_distance_by_hand()
    assert expected < 0.75  # float32 rounding puts the ratio just above 0.25: a match in the devkit
    got = iou_distance_matrix(GT_BOX[None], PRED_BOX[None], [True], [True])[0, 0]
    assert got == expected
    # in float64 (what we computed before) the ratio is exactly 0.25 and the pair does not match
    assert iou_distance_matrix(GT_BOX[None], PRED_BOX[None])[0, 0] == 0.75


def test_float32_box_near_iou_quarter_matches_like_the_devkit(build):
    gt_frame, pred_frame = build.gt_frame, build.pred_frame
    gt = gt_frame([], tes=[(GT_BOX, 0)])
    pred = pred_frame([], tes=[(PRED_BOX, 0, 0.9)])
    # one attribute with one GT and one matching prediction: AP 1; the other 12 are absent: 1 each
    assert score(gt, pred)['DET_t'] == pytest.approx(1.0)
    # the same boxes as float64 arrays are scored in float64: IoU exactly 0.25, no match, AP 0
    pred64 = pred_frame([], tes=[(PRED_BOX.astype(np.float64), 0, 0.9)])
    gt64 = gt_frame([], tes=[(GT_BOX, 0)])
    gt64['annotation']['traffic_element'][0]['points'] = GT_BOX.astype(np.float64)
    assert score(gt64, pred64)['DET_t'] == pytest.approx(12 / 13)


def test_mixed_dtype_boxes_promote_to_float64():
    """A float32 GT and a float64 prediction: every op involving the prediction is float64."""
    p64 = PRED_BOX.astype(np.float64)
    d = iou_distance_matrix(GT_BOX[None], p64[None], [True], [False])[0, 0]
    # corners: x1 = max(pred 0.66 (f64), gt 0) -> pred (f64); x2 = min(pred 1.76 (f64), gt 1.1 (f32)) -> gt (f32)
    inter = float(F32(1.1)) - float(F32(0.66))          # f32 - f64 -> f64
    area_p = float(F32(1.76)) - float(F32(0.66))         # f64
    area_g = float(F32(F32(1.1) * F32(1)))               # f32
    union = area_p + area_g - inter                      # f64
    assert d == 1 - inter / union


# --- 2. ego distance is BLAS nrm2: the float64 norm rounded to float32 ----------------------

NEAR_POINT = F32([55, 0.1, 0.3])  # |p| = 55.0009090834...; float32 arithmetic gives 55.00091, nrm2 55.000908


def test_relaxation_uses_the_correctly_rounded_float32_norm():
    norm = F32(np.sqrt(np.sum(NEAR_POINT.astype(np.float64) ** 2)))
    assert norm != np.sqrt(np.sum(NEAR_POINT * NEAR_POINT))  # the float32 sum of squares differs by an ulp
    lane = np.stack([np.linspace(55, 65, 11), np.full(11, 0.1), np.full(11, 0.3)], 1).astype(np.float32)
    assert relaxation_factors([lane])[0] == max(0.5, 1 - 5e-3 * float(norm))


def test_relaxation_ulp_decides_a_match_at_the_threshold(build):
    lane = np.stack([np.linspace(55, 65, 11), np.full(11, 0.1), np.full(11, 0.3)], 1).astype(np.float32)
    r_devkit = 1 - 5e-3 * float(F32(np.sqrt(np.sum(NEAR_POINT.astype(np.float64) ** 2))))
    r_float32 = 1 - 5e-3 * float(np.sqrt(np.sum(NEAR_POINT * NEAR_POINT)))
    assert r_devkit > r_float32
    shift = (1 / r_devkit + 1 / r_float32) / 2  # relaxed Fréchet just above 1 m for the devkit, below with float32
    assert shift * r_devkit > 1.0 > shift * r_float32
    pred = lane.astype(np.float64) + [0, shift, 0]
    out = score(build.gt_frame([lane]), build.pred_frame([pred]))
    assert out['DET_l'] == pytest.approx(2 / 3)  # misses the 1 m threshold, passes 2 m and 3 m


# --- 3. lane-segment output carries UniScore's other components -----------------------------

def test_lanesegment_reports_det_t_and_top_lste():
    token = ('val', '0', '0')
    gt = {token: {'annotation': {'lane_segment': [], 'area': [], 'traffic_element': [
        {'id': 't', 'category': 1, 'attribute': 2, 'points': GT_BOX}],
        'topology_lsls': np.zeros((0, 0), np.int8), 'topology_lste': np.zeros((0, 1), np.int8)}}}
    pred = {'results': {token: {'predictions': {'lane_segment': [], 'area': [], 'traffic_element': [
        {'id': 'p', 'category': 1, 'attribute': 2, 'points': PRED_BOX, 'confidence': 0.5}],
        'topology_lsls': np.zeros((0, 0)), 'topology_lste': np.zeros((0, 1))}}}}
    out = evaluate_lanesegment(gt, pred)
    assert out['DET_t'] == pytest.approx(1.0)  # the float32 IoU match of test 1
    assert out['TOP_lste'] == 0.0  # no frame with a non-empty lste matrix

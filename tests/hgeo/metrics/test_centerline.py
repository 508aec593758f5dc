import itertools

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hgeo.metrics import evaluate_centerline
from hgeo.metrics.devkit_parity import stable_argsort

T = ('val', 'seg', '1')
LANES_Y = (-3.5, 0.0, 3.5)
CHAIN = [[0, 1, 0], [0, 0, 1], [0, 0, 0]]


def one(gt_frame, pred_frame):
    return evaluate_centerline({T: gt_frame}, {'method': 'm', 'results': {T: pred_frame}})


@pytest.fixture
def chain(build):
    lanes = [build.straight(0, 20, y) for y in LANES_Y]
    return lanes, build.gt_frame(lanes, lclc=CHAIN)


# worked results of the reference evaluator
def test_perfect_prediction_scores_one(build):
    lanes = [build.straight(0, 20, y) for y in LANES_Y]
    tes = [([[100, 100], [200, 200]], 1), ([[300, 100], [350, 150]], 5)]
    gt = {T: build.gt_frame(lanes, tes, CHAIN, [[1, 0], [0, 0], [0, 1]])}
    assert evaluate_centerline(gt, build.copy_as_prediction(gt)) == pytest.approx(
        {'DET_l': 1, 'DET_t': 1, 'TOP_ll': 1, 'TOP_lt': 1, 'OLS': 1})


def test_lateral_shift_near_ego(build):
    lanes = [build.straight(0, 20, y) for y in LANES_Y]
    out = one(build.gt_frame(lanes), build.pred_frame([lane + [0, 1.5, 0] for lane in lanes]))
    assert out['DET_l'] == pytest.approx(2 / 3, abs=1e-6)


def test_relaxation_far_from_ego(build):
    lane = build.straight(60, 70, 0)
    out = one(build.gt_frame([lane]), build.pred_frame([lane + [0, 1.3, 0]]))
    assert out['DET_l'] == pytest.approx(1.0)  # 1.3 * 0.7 = 0.91 < 1
    near = build.straight(0, 10, 0)
    assert one(build.gt_frame([near]), build.pred_frame([near + [0, 1.3, 0]]))['DET_l'] == pytest.approx(2 / 3, abs=1e-6)


def test_reversed_lane_scores_zero(build):
    lane = build.straight(0, 30, 0)
    assert one(build.gt_frame([lane]), build.pred_frame([lane[::-1]]))['DET_l'] == 0.0


def test_greedy_nearest_gt_matching(build):
    # GT lanes at y=0 and y=1.6. Prediction A (conf .9) sits on y=0.7 -> nearest GT 0;
    # prediction B (conf .8) sits on y=0.1 -> nearest GT 0 too -> FP, although GT 1 is 1.5 m away.
    gts = [build.straight(0, 20, 0.0), build.straight(0, 20, 1.6)]
    preds = [build.straight(0, 20, 0.7), build.straight(0, 20, 0.1)]
    out = one(build.gt_frame(gts), build.pred_frame(preds, [0.9, 0.8]))
    # thr 1: TP, FP -> recall .5 precision 1 -> 6/11; thr 2 and 3: same
    assert out['DET_l'] == pytest.approx(6 / 11, abs=1e-6)


def test_box_at_iou_one_third_matches(build):
    lane = [build.straight(0, 20, 0)]
    gt = build.gt_frame(lane, [([[0, 0], [2, 1]], 2)], lcte=[[1]])
    pred = build.pred_frame(lane, None, [([[1, 0], [3, 1]], 2, 0.9)], lcte=[[0.9]])
    out = one(gt, pred)
    assert out['DET_t'] == pytest.approx(1.0)
    assert out['TOP_lt'] == pytest.approx(1.0)


def test_box_at_iou_below_quarter_misses(build):
    lane = [build.straight(0, 20, 0)]
    gt = build.gt_frame(lane, [([[0, 0], [4, 1]], 2)])
    pred = build.pred_frame(lane, None, [([[3, 0], [7, 1]], 2, 0.9)])
    assert one(gt, pred)['DET_t'] == pytest.approx(12 / 13)  # attribute 2 scores 0, the other 12 score 1


def test_det_t_per_attribute(build):
    lane = [build.straight(0, 20, 0)]
    boxes = [([[0, 0], [10, 10]], 1), ([[20, 0], [30, 10]], 4)]
    gt = build.gt_frame(lane, boxes)
    # right boxes, but the second has the wrong attribute (5 instead of 4)
    pred = build.pred_frame(lane, None, [(boxes[0][0], 1, 0.9), (boxes[1][0], 5, 0.8)])
    assert one(gt, pred)['DET_t'] == pytest.approx(11 / 13)  # attrs 4 and 5 score 0


def test_chain_topology_cases(build, chain):
    lanes, gt = chain
    pred = np.array(CHAIN, float) * 0.9
    half = pred.copy()
    half[0, 1] = 0.5
    first = pred.copy()
    first[0, 2] = 0.95
    last = pred.copy()
    last[0, 2] = 0.6
    tops = [one(gt, build.pred_frame(lanes, None, lclc=m))['TOP_ll'] for m in (half, first, last)]
    assert tops == pytest.approx([2 / 3, 5 / 6, 1.0])


def test_empty_frames_and_no_traffic_elements(build):
    lane = build.straight(0, 20, 0)
    gt = {('v', 's', '1'): build.gt_frame([]), ('v', 's', '2'): build.gt_frame([lane])}
    sub = {'results': {('v', 's', '1'): build.pred_frame([]), ('v', 's', '2'): build.pred_frame([lane])}}
    out = evaluate_centerline(gt, sub)
    assert out['DET_l'] == 1.0 and out['DET_t'] == 1.0 and out['TOP_ll'] == 1.0
    assert out['TOP_lt'] == 0.0  # no frame has traffic elements: TOP_lt has nothing to average
    assert out['OLS'] == pytest.approx(0.75)


def test_predictions_without_gt_score_zero(build):
    gt = {T: build.gt_frame([])}
    out = evaluate_centerline(gt, {'results': {T: build.pred_frame([build.straight(0, 9, 0)])}})
    assert out['DET_l'] == 0.0


# properties
def random_scene(build, seed, frames=3, noise=0.8, tie_levels=5):
    rng = np.random.default_rng(seed)
    gt, results = {}, {}
    for f in range(frames):
        g, p, k = int(rng.integers(0, 7)), int(rng.integers(0, 12)), int(rng.integers(0, 4))
        gl = [build.straight(rng.uniform(-40, 20), rng.uniform(25, 60), rng.uniform(-20, 20)) for _ in range(g)]
        pl = [(gl[rng.integers(g)] if g else build.straight(0, 10, 0)) + rng.normal(0, noise, (11, 3))
              for _ in range(p)]
        boxes = [rng.uniform(0, 500, 2) for _ in range(k)]
        tes = [([b, b + 50], int(rng.integers(0, 3))) for b in boxes]
        ptes = [([box[0] + rng.normal(0, 10, 2), box[1] + rng.normal(0, 10, 2)], a, float(rng.integers(1, 4)) / 4)
                for box, a in tes]
        if tie_levels:
            conf = [float(c) for c in rng.integers(1, tie_levels + 1, p) / tie_levels]
        else:  # all distinct, also across frames
            conf = [float(c) for c in (rng.permutation(p) + 1 + 100 * f) / 1000]
        token = ('val', 's', str(f))
        gt[token] = build.gt_frame(gl, tes, rng.integers(0, 2, (g, g)), rng.integers(0, 2, (g, k)))
        results[token] = build.pred_frame(pl, conf, ptes, np.round(rng.uniform(0, 1, (p, p)), 1),
                                          np.round(rng.uniform(0, 1, (p, k)), 1))
    return gt, {'method': 'rand', 'results': results}


@settings(max_examples=15, deadline=None)
@given(st.integers(0, 10_000))
def test_equals_loop_reference_including_ties(build, ref, seed):
    gt, sub = random_scene(build, seed)
    got, want = evaluate_centerline(gt, sub), ref.centerline(gt, sub)
    assert got == pytest.approx(want, abs=1e-6)


@settings(max_examples=10, deadline=None)
@given(st.integers(0, 10_000), st.randoms(use_true_random=False))
def test_invariant_to_permuting_predictions(build, seed, rnd):
    # with distinct confidences the order of the list cannot matter; with ties the devkit's
    # (unstable) argsort decides, which test_equals_loop_reference_including_ties covers
    gt, sub = random_scene(build, seed, tie_levels=0)
    base = evaluate_centerline(gt, sub)
    for frame in sub['results'].values():
        p = frame['predictions']
        perm = list(range(len(p['lane_centerline'])))
        rnd.shuffle(perm)
        p['lane_centerline'] = [p['lane_centerline'][i] for i in perm]
        p['topology_lclc'] = p['topology_lclc'][np.ix_(perm, perm)]
        p['topology_lcte'] = p['topology_lcte'][perm]
    assert evaluate_centerline(gt, sub) == pytest.approx(base, abs=1e-9)


def tie_preserving_order(conf, rnd):
    """A random order of range(len(conf)) that keeps the relative order of equal confidences."""
    groups = {}
    for i, c in enumerate(conf):
        groups.setdefault(c, []).append(i)
    labels = [c for c in conf]
    rnd.shuffle(labels)
    nxt = {c: iter(v) for c, v in groups.items()}
    return [next(nxt[c]) for c in labels]


def permute_frame(p, lane_perm, te_perm):
    p['lane_centerline'] = [p['lane_centerline'][i] for i in lane_perm]
    p['traffic_element'] = [p['traffic_element'][i] for i in te_perm]
    p['topology_lclc'] = p['topology_lclc'][np.ix_(lane_perm, lane_perm)]
    p['topology_lcte'] = p['topology_lcte'][np.ix_(lane_perm, te_perm)]


@settings(max_examples=10, deadline=None)
@given(st.integers(0, 10_000), st.integers(1, 4), st.randoms(use_true_random=False))
def test_permuting_tied_predictions_the_devkit_way(build, ref, seed, levels, rnd):
    """Ties (confidences on 1-4 levels, lanes and traffic elements): a permutation that keeps the
    relative order of equal confidences leaves every metric unchanged when ties resolve in list
    order (stable argsort), and under the default argsort we still give exactly what the devkit's
    argsort gives on the permuted lists (the loop reference makes the devkit's calls)."""
    gt, sub = random_scene(build, seed, tie_levels=levels)
    with stable_argsort():
        base = evaluate_centerline(gt, sub)
    for frame in sub['results'].values():
        p = frame['predictions']
        permute_frame(p, tie_preserving_order([x['confidence'] for x in p['lane_centerline']], rnd),
                      tie_preserving_order([x['confidence'] for x in p['traffic_element']], rnd))
    with stable_argsort():
        assert evaluate_centerline(gt, sub) == pytest.approx(base, abs=1e-9)
    assert evaluate_centerline(gt, sub) == pytest.approx(ref.centerline(gt, sub), abs=1e-6)


def test_tie_preserving_order_keeps_ties_in_order():
    import random
    conf = [0.5, 1.0, 0.5, 0.25, 1.0, 0.5]
    for k in range(20):
        order = tie_preserving_order(conf, random.Random(k))
        assert sorted(order) == list(range(6))
        for c in set(conf):
            tied = [i for i in order if conf[i] == c]
            assert tied == sorted(tied)


def noisy_det_l(build, seed, noise, draws):
    """Mean DET_l over `draws` noise draws of one scene family (draw d: seed, d; the same GT and
    unit noise at every sigma, so sigma alone changes)."""
    return float(np.mean([evaluate_centerline(*random_scene(build, seed * 100 + d, frames=3, noise=noise,
                                                            tie_levels=0))['DET_l'] for d in range(draws)]))


@settings(max_examples=8, deadline=None)
@given(st.integers(0, 10_000), st.floats(0.05, 1.0), st.floats(2.0, 4.0))
def test_metrics_fall_with_noise_on_average(build, seed, sigma1, factor):
    """Mean DET_l over a few noise draws at sigma1 is >= at sigma2 = factor * sigma1."""
    lo = noisy_det_l(build, seed, sigma1, 3)
    hi = noisy_det_l(build, seed, sigma1 * factor, 3)
    assert lo >= hi, (lo, hi)


def test_metrics_fall_with_noise_from_near_perfect_to_useless(build):
    scores = [np.mean([evaluate_centerline(*random_scene(build, s, frames=4, noise=noise, tie_levels=0))['DET_l']
                       for s in range(4)]) for noise in (0.05, 0.6, 1.5, 3.0)]
    assert all(a > b for a, b in itertools.pairwise(scores)), scores

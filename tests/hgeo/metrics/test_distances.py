import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from hgeo.metrics.distances import (
    chamfer_from_distances,
    iou_distance_matrix,
    pack_polylines,
    pairwise_chamfer,
    pairwise_frechet,
)
from hgeo.metrics.prefilter import box_lower_bound, centerline_matrix, relaxation_factors

coords = st.floats(-30, 30, allow_nan=False, width=32)
polyline = st.integers(1, 7).flatmap(lambda n: arrays(np.float64, (n, 3), elements=coords))


# smoke: hand-computed values
def test_frechet_parallel_lines_is_offset():
    a = np.array([[0, 0, 0], [1, 0, 0], [2, 0, 0]], float)
    assert pairwise_frechet([a], [a + [0, 1.5, 0]])[0, 0] == pytest.approx(1.5)


def test_frechet_reversed_line_is_length():
    a = np.array([[0, 0, 0], [5, 0, 0], [10, 0, 0]], float)
    assert pairwise_frechet([a], [a[::-1]])[0, 0] == pytest.approx(10.0)


def test_chamfer_hand_value():
    gt = np.array([[0, 0, 0], [2, 0, 0]], float)
    pred = np.array([[0, 1, 0]], float)
    # pred->gt: 1; gt->pred: (1 + sqrt(5)) / 2
    assert pairwise_chamfer([gt], [pred])[0, 0] == pytest.approx((1 + (1 + 5 ** 0.5) / 2) / 2)


def test_chamfer_drops_closing_gt_point():
    ring = np.array([[0, 0, 0], [4, 0, 0], [4, 4, 0], [0, 0, 0]], float)
    pred = np.array([[0, 0, 0], [4, 0, 0], [4, 4, 0]], float)
    assert pairwise_chamfer([ring], [pred])[0, 0] == 0.0
    assert pairwise_chamfer([ring], [pred], drop_closing_gt_point=False)[0, 0] == 0.0


def test_relaxation_factor_values():
    near = np.array([[10, 0, 0], [20, 0, 0]], np.float32)
    far = np.array([[60, 0, 0], [70, 0, 0]], np.float32)
    very_far = np.array([[200, 0, 0]], np.float32)
    np.testing.assert_allclose(relaxation_factors([near, far, very_far]), [0.95, 0.7, 0.5])


def test_iou_distance_third():
    g = np.array([[[0, 0], [2, 1]]], float)
    p = np.array([[[1, 0], [3, 1]]], float)
    assert iou_distance_matrix(g, p)[0, 0] == pytest.approx(1 - 1 / 3)


# property: vectorized equals plain dynamic programming
@settings(max_examples=60, deadline=None)
@given(st.lists(polyline, min_size=1, max_size=3), st.lists(polyline, min_size=1, max_size=4))
def test_frechet_matches_dp_reference(ref, gts, preds):
    got = pairwise_frechet(gts, preds)
    want = np.array([[ref.frechet(p, g) for p in preds] for g in gts])
    np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-12)


@settings(max_examples=40, deadline=None)
@given(st.lists(polyline, min_size=1, max_size=3), st.lists(polyline, min_size=1, max_size=4))
def test_chamfer_matches_reference_and_bounds(ref, gts, preds):
    cham = pairwise_chamfer(gts, preds)
    want = np.array([[ref.chamfer(g, p) for p in preds] for g in gts])
    np.testing.assert_allclose(cham, want, rtol=1e-12, atol=1e-12)
    a, la = pack_polylines(gts)
    b, lb = pack_polylines(preds)
    assert np.all(box_lower_bound(a, la, b, lb) <= cham + 1e-12)
    assert np.all(cham <= pairwise_frechet(gts, preds) + 1e-12)


@settings(max_examples=40, deadline=None)
@given(st.lists(polyline, min_size=1, max_size=4), st.lists(polyline, min_size=1, max_size=5))
def test_prefiltered_matrix_equals_devkit_loop(ref, gts, preds):
    gts = [g.astype(np.float32) for g in gts]
    np.testing.assert_allclose(centerline_matrix(gts, preds), ref.lane_matrix(gts, preds), rtol=1e-12)


# shape / exception / empty input
def test_pairwise_shapes_and_empty():
    a = np.zeros((3, 3))
    assert pairwise_frechet([], [a]).shape == (0, 1)
    assert pairwise_chamfer([a, a], []).shape == (2, 0)
    assert centerline_matrix([], []).shape == (0, 0)


def test_pack_rejects_mixed_dims():
    with pytest.raises(ValueError, match=r'\(3, 2\)'):
        pack_polylines([np.zeros((3, 3)), np.zeros((3, 2))])


def test_chamfer_from_distances_counts_rows():
    d = np.array([[[1.0, 2.0], [3.0, 0.5]]]).transpose(1, 2, 0)  # (L, M, K)
    # gt rows: min 1, 0.5 -> 0.75; pred cols: min 1, 0.5 -> 0.75
    assert chamfer_from_distances(d, np.array([2]), np.array([2]))[0] == pytest.approx(0.75)

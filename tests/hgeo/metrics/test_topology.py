import numpy as np
import pytest

from hgeo.metrics.topology import FILL, matched_adjacency, topology_score, vertex_aps

CHAIN = np.array([[0, 1, 0], [0, 0, 1], [0, 0, 0]], np.int8)
IDENT = np.arange(3)


def top(pred):
    return topology_score([(CHAIN, np.asarray(pred, float), IDENT, IDENT)])


def test_chain_exact_prediction_is_one():
    assert top(CHAIN * 0.9) == pytest.approx(1.0)


def test_chain_edge_at_exactly_half_is_dropped():
    pred = CHAIN * 0.9
    pred[0, 1] = 0.5
    assert top(pred) == pytest.approx(4 / 6)


def test_chain_false_positive_ranked_first():
    pred = CHAIN * 0.9
    pred[0, 2] = 0.95
    assert top(pred) == pytest.approx(5 / 6)


def test_chain_false_positive_ranked_last():
    pred = CHAIN * 0.9
    pred[0, 2] = 0.6
    assert top(pred) == pytest.approx(1.0)


def test_unmatched_vertex_fills():
    out = matched_adjacency(CHAIN, np.ones((1, 1)), np.array([0]), np.array([0]))
    assert out[0, 0] == 1.0 and out[0, 1] == 0.0 and out[0, 2] == pytest.approx(FILL)


def test_ties_resolved_like_devkit_argsort():
    gt = np.array([[1, 0, 1, 0]])
    pred = np.array([[0.9, 0.9, 0.9, 0.1]])
    order = np.argsort(-pred[0, :3])
    hits = np.isin(order, [0, 2]).astype(float)
    want = sum(np.cumsum(hits)[i] / (i + 1) for i in range(3) if hits[i]) / 2
    assert vertex_aps(gt, pred)[0] == pytest.approx(want)


def test_empty_frames_are_skipped():
    assert topology_score([(np.zeros((0, 0), np.int8), np.zeros((0, 0)), IDENT[:0], IDENT[:0])]) == 0.0
    with pytest.raises(ValueError, match='does not fit'):
        matched_adjacency(CHAIN, np.zeros((2, 2)), IDENT, IDENT)

import numpy as np
import pytest

from hgeo.metrics.matching import confidence_order, greedy_match


def test_greedy_compares_only_nearest_gt():
    # pred 0 (conf .9) takes GT 0; pred 1's nearest is GT 0 too -> FP even though GT 1 is within 1 m
    d = np.array([[0.2, 0.3], [5.0, 0.8]])
    tp, match = greedy_match(d, confidence_order([0.9, 0.5]), [1.0])
    assert tp.tolist() == [[1, 0]]
    assert match.tolist() == [[0, -1]]


def test_confidence_decides_who_gets_the_gt():
    d = np.array([[0.9, 0.1]])
    tp, _ = greedy_match(d, confidence_order([0.9, 0.5]), [1.0, 0.5])
    assert tp.tolist() == [[1, 0], [0, 1]]


def test_strict_and_inclusive_thresholds():
    d = np.array([[1.0]])
    assert greedy_match(d, np.array([0]), [1.0])[0].tolist() == [[0]]
    assert greedy_match(d, np.array([0]), [1.0], inclusive=True)[0].tolist() == [[1]]


def test_empty_inputs_and_bad_order():
    assert greedy_match(np.zeros((0, 3)), np.arange(3), [1.0])[0].shape == (1, 3)
    with pytest.raises(ValueError, match=r'\(2,\)'):
        greedy_match(np.zeros((1, 2)), np.arange(3), [1.0])

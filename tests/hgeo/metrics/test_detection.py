"""hgeo.metrics.detection: AP per threshold pooled over frames, from hand-made distance matrices."""

import numpy as np
import pytest

from hgeo.metrics.ap import ap_area
from hgeo.metrics.detection import detection_ap, filtered


def test_thresholds_decide_which_predictions_are_true_positives():
    # frame 0: GT 0 at 0.5 from prediction 0, GT 1 at 1.5 from prediction 1; frame 1: one GT, no prediction
    f0 = (np.array([[0.5, 9.0], [9.0, 1.5]], np.float32), [0.9, 0.8])
    f1 = (np.zeros((1, 0), np.float32), [])
    aps, matches = detection_ap([f0, f1], [1.0, 2.0])
    # 3 GT in all. At 1.0: one TP (the more confident), recall 1/3 at precision 1 -> 11-point AP 4/11.
    # At 2.0: both TP, recall 2/3 at precision 1 -> 7/11.
    np.testing.assert_allclose(aps, [4 / 11, 7 / 11], rtol=1e-6)
    assert matches[0].tolist() == [[0, -1], [0, 1]] and matches[1].shape == (2, 0)


def test_inclusive_matching_and_the_area_ap():
    frame = (np.array([[1.0]], np.float32), [0.7])
    assert detection_ap([frame], [1.0])[0].tolist() == [0.0]  # devkit: distance < threshold
    aps, _ = detection_ap([frame], [1.0], ap_fn=ap_area, inclusive=True)  # MapTR: <=
    assert aps.tolist() == [1.0] and aps.dtype == np.float32


def test_a_distance_matrix_that_does_not_fit_the_confidences_is_refused():
    with pytest.raises(ValueError, match=r"distance matrix \(1, 2\) does not fit 3 confidences"):
        detection_ap([(np.zeros((1, 2)), [0.1, 0.2, 0.3])], [1.0])


def test_filtered_keeps_one_class():
    dist = np.arange(12, dtype=np.float32).reshape(3, 4)
    sub, conf = filtered(dist, np.array([True, False, True]), np.array([False, True, True, False]), [1, 2, 3, 4])
    assert sub.tolist() == [[1.0, 2.0], [9.0, 10.0]] and conf == [2, 3]

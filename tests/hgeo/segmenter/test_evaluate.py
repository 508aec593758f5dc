"""Segmenter scoring (``hgeo.segmenter.evaluate``): the confusion matrix and IoU."""

import numpy as np
import pytest

from hgeo.segmenter.config import SEG_CLASSES
from hgeo.segmenter.evaluate import confusion, iou_from_confusion


def test_iou_of_a_perfect_prediction_is_one_and_of_a_known_mistake_exact():
    rng = np.random.default_rng(0)
    label = rng.integers(0, len(SEG_CLASSES), size=(3, 20, 30))
    assert all(v == 1.0 for v in iou_from_confusion(confusion(label, label)).values())
    road, div = SEG_CLASSES.index("road"), SEG_CLASSES.index("divider")
    label = np.full((1, 4, 4), road)
    label[0, 0, :2] = div  # two divider pixels
    pred = label.copy()
    pred[0, 0, 0] = road  # one missed
    iou = iou_from_confusion(confusion(pred, label))
    assert iou["divider"] == 0.5 and iou["road"] == 14 / 15 and iou["stop_line"] is None
    with pytest.raises(ValueError, match="same shape"):
        confusion(pred, label[:, :2])

"""Segmenter augmentation (``hgeo.segmenter.augment``)."""

import pytest
import torch

from hgeo.segmenter.augment import Photometric
from hgeo.segmenter.config import SegmenterConfig


def test_augmentation_changes_pixels_not_labels_and_is_seeded():
    x = torch.rand(4, 3, 16, 24)
    y = torch.randint(0, 6, (4, 16, 24))
    aug = Photometric(SegmenterConfig().augment)
    torch.manual_seed(1)
    a, la = aug(x, y)
    torch.manual_seed(1)
    b, lb = aug(x, y)
    assert torch.equal(a, b) and torch.equal(la, lb)
    assert a.shape == x.shape and a.min() >= 0 and a.max() <= 1 and not torch.allclose(a, x)
    for i in range(4):  # a label is either unchanged or mirrored, as its image
        assert torch.equal(la[i], y[i]) or torch.equal(la[i], y[i].flip(-1))
    with pytest.raises(ValueError, match="labels"):
        aug(x, y[:, :8])

"""The segmenter network (``hgeo.segmenter.model``)."""

import pytest
import torch

from hgeo.segmenter.config import SEG_CLASSES, SegModelConfig
from hgeo.segmenter.model import UNet


def test_unet_keeps_any_input_size():
    net = UNet(SegModelConfig(channels=(4, 8, 8), blocks=1)).eval()
    with torch.no_grad():
        for h, w in ((37, 61), (32, 64), (9, 9)):
            assert net(torch.rand(2, 3, h, w)).shape == (2, len(SEG_CLASSES), h, w)
    with pytest.raises(ValueError, match=r"\(B, 3, h, w\)"):
        net(torch.rand(3, 8, 8))

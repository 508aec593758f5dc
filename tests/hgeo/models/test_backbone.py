"""hgeo.models.backbone: the stride-8 feature map, and each image's features are its own (GroupNorm,
not BatchNorm: the six cameras of a frame and the frames of a batch do not mix)."""

import math

import pytest
import torch

from hgeo.models.backbone import Backbone, BasicBlock


@pytest.mark.parametrize("hw", [(36, 64), (37, 65), (72, 128)])
def test_features_are_at_stride_8(hw):
    torch.manual_seed(0)
    net = Backbone((8, 16, 32, 32), 24)
    out = net(torch.randn(2, 3, *hw))
    assert out.shape == (2, 24, math.ceil(hw[0] / 8), math.ceil(hw[1] / 8))


def test_each_image_is_encoded_alone():
    torch.manual_seed(0)
    net = Backbone((8, 16, 32, 32), 16).train()  # train mode: a BatchNorm would mix the batch here
    x = torch.randn(3, 3, 32, 48)
    torch.testing.assert_close(net(x)[1], net(x[1:2])[0])
    assert not torch.allclose(net(x)[0], net(x)[1])


def test_basic_block_projects_only_when_the_shape_changes():
    assert BasicBlock(8, 8, 1).down is None
    assert BasicBlock(8, 16, 1).down is not None and BasicBlock(8, 8, 2).down is not None
    block = BasicBlock(8, 8, 1)
    assert (block(torch.randn(1, 8, 5, 5)) >= 0).all()  # ends in a ReLU

"""`train.freeze`: frozen modules get no gradient, no optimiser state, and keep their batch-norm statistics."""

from __future__ import annotations

import pytest
import torch

from hgeo.train.config import TrainConfig
from hgeo.train.param_groups import freeze, param_groups


class Net(torch.nn.Module):
    def __init__(self):
        super().__init__()
        self.backbone = torch.nn.Sequential(torch.nn.Linear(3, 4), torch.nn.BatchNorm1d(4))
        self.head = torch.nn.Linear(4, 1)

    def forward(self, x):
        return self.head(self.backbone(x))


def test_a_frozen_module_does_not_move():
    torch.manual_seed(0)
    net = Net()
    net.train()
    freeze(net, ['backbone'])
    assert not net.backbone.training and net.head.training
    before = {k: v.clone() for k, v in net.state_dict().items()}
    groups = param_groups(net, TrainConfig(lr=0.1, weight_decay=0.0))
    assert sum(len(g['params']) for g in groups) == 2  # the head's weight and bias only
    opt = torch.optim.AdamW(groups, lr=0.1)
    for _ in range(3):
        opt.zero_grad()
        net(torch.randn(8, 3)).pow(2).mean().backward()
        opt.step()
    after = net.state_dict()
    for k, was in before.items():
        assert torch.equal(was, after[k]) == k.startswith('backbone.'), k  # running stats included


def test_an_unknown_module_is_named():
    with pytest.raises(ValueError, match=r"'neck' is not a module of the model; expected some of backbone, head"):
        freeze(Net(), ['neck'])

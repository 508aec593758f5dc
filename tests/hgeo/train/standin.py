"""TEST INPUT ONLY: a trivially small stand-in for TopoModel/Criterion that honours the Outputs
contract of docs/hgeo_design.md, and a synthetic dataset of Batch samples. Used so the loop tests
do not depend on the real model's speed or on rendered data."""

from __future__ import annotations

import torch
from torch import nn

Q, QT, NP = 4, 2, 11


class StandInModel(nn.Module):
    def __init__(self, model_cfg=None):
        super().__init__()
        self.lin = nn.Linear(6 * 3, 64)
        self.drop = nn.Dropout(0.2)  # exercises the RNG state on resume
        self.lane = nn.Linear(64, Q * (1 + NP * 3))
        self.te = nn.Linear(64, QT * (14 + 4))
        self.topo = nn.Linear(64, Q * Q + Q * QT)

    def forward(self, batch):
        x = batch.images.mean(dim=(-1, -2)).flatten(1)
        h = self.drop(torch.relu(self.lin(x)))
        B = x.shape[0]
        lane = self.lane(h).view(B, Q, 1 + NP * 3)
        te = self.te(h).view(B, QT, 18)
        topo = self.topo(h)
        return {
            'lane_logits': lane[..., 0],
            'lane_points': lane[..., 1:].view(B, Q, NP, 3) * 10,
            'te_logits': te[..., :14],
            'te_boxes': te[..., 14:].sigmoid(),
            'topology_ll': topo[:, :Q * Q].view(B, Q, Q),
            'topology_lt': topo[:, Q * Q:].view(B, Q, QT),
            'aux': [],
        }


class StandInCriterion(nn.Module):
    def forward(self, outputs, batch):
        n = min(Q, batch.lanes.shape[1])
        pts = outputs['lane_points'][:, :n]
        valid = batch.lane_valid[:, :n].float()
        l1 = ((pts - batch.lanes[:, :n]).abs().mean(dim=(-1, -2)) * valid).sum() / valid.sum().clamp(min=1)
        target = torch.zeros_like(outputs['lane_logits'])
        target[:, :n] = valid
        cls = nn.functional.binary_cross_entropy_with_logits(outputs['lane_logits'], target)
        return {'lane_cls': cls, 'lane_pts': l1}


def standin_factory(model_cfg):
    return StandInModel(model_cfg), StandInCriterion(), None


def standin_total(losses, weights):
    return sum(losses.values())


def sample(i: int, hw=(18, 32)) -> dict:
    g = torch.Generator().manual_seed(i)
    n, t = 3, 1
    lanes = torch.zeros(n, NP, 3)
    lanes[..., 0] = torch.linspace(0, 30, NP)
    lanes[..., 1] = torch.arange(n).view(n, 1) * 3.5 - 3.5 + 0.1 * i
    k = torch.tensor([[20.0, 0, 16], [0, 20.0, 9], [0, 0, 1]])
    return {
        'images': torch.randn(6, 3, *hw, generator=g),
        'intrinsics': k.expand(6, 3, 3).clone(),
        'ego_SE3_cam': torch.eye(4).expand(6, 4, 4).clone(),
        'prior_bev': torch.zeros(4, 20, 10),
        'lanes': lanes,
        'te_boxes': torch.tensor([[0.5, 0.3, 0.1, 0.1]]),
        'te_labels': torch.tensor([1]),
        'topology_ll': torch.eye(n).roll(1, 1),
        'topology_lt': torch.ones(n, t),
        'token': ('train', '00000', str(1600000000000000 + i * 500000)),
        'image_hw': (900, 1600),
    }


class SyntheticDataset(torch.utils.data.Dataset):
    def __init__(self, n: int = 6):
        self.items = [sample(i) for i in range(n)]

    def __len__(self):
        return len(self.items)

    def __getitem__(self, i):
        return self.items[i]

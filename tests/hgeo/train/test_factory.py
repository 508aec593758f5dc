"""hgeo.train.factory: the model, criterion and loss weights of a config belong together."""

import torch

from hgeo.data import collate
from hgeo.models import Criterion, GCLConfig, TopoModel, loss_names, tiny_config
from hgeo.models.criterion import total_loss
from hgeo.train.factory import build_model

from .standin import sample


def test_build_model_gives_a_model_its_criterion_scores():
    cfg = tiny_config(gcl=GCLConfig(proj_dim=16, contrastive=False))
    torch.manual_seed(0)
    model, criterion, weights = build_model(cfg)
    assert isinstance(model, TopoModel) and isinstance(criterion, Criterion) and weights == cfg.loss_weights
    batch = collate([sample(0), sample(1)])
    losses = criterion(model(batch), batch)
    assert tuple(losses) == loss_names(cfg)
    total_loss(losses, weights).backward()
    assert model.backbone.stem[0].weight.grad.abs().sum() > 0
    torch.manual_seed(0)
    again, _, _ = build_model(cfg)  # the same seed builds the same weights
    assert all(torch.equal(a, b) for a, b in zip(model.state_dict().values(), again.state_dict().values(), strict=True))

"""The AdamW parameter groups of a model: which parameters decay, and the backbone's learning rate."""

from __future__ import annotations


def param_groups(model, tc) -> list[dict]:
    """AdamW groups: weight decay except on biases and norms; the backbone at `lr * backbone_lr_mult`
    (the scheduler scales every group's initial lr alike).

    Args:
        model: parameters named `backbone.*` are the backbone's.
        tc: `hgeo.train.config.TrainConfig` (`lr`, `weight_decay`, `backbone_lr_mult`).

    Returns:
        [{'params', 'weight_decay', 'lr'}], in a fixed order (backbone last, no-decay after decay).
    """
    groups: dict[tuple[bool, bool], list] = {}
    for name, p in model.named_parameters():
        if p.requires_grad:
            backbone = name.startswith('backbone.')
            groups.setdefault((backbone, p.ndim <= 1 or name.endswith('.bias')), []).append(p)
    return [{'params': ps, 'weight_decay': 0.0 if no_decay else tc.weight_decay,
             'lr': tc.lr * (tc.backbone_lr_mult if backbone else 1.0)}
            for (backbone, no_decay), ps in sorted(groups.items())]


def freeze(model, names) -> None:
    """Stop training the top-level modules `names` of `model` (`train.freeze`): no gradient, and eval
    mode, so that their batch norms keep the running statistics they came with. Call it again after
    every `model.train()`, which puts the modules back in training mode.

    Raises:
        ValueError: a name is not a top-level module of `model`; the message lists them.
    """
    children = dict(model.named_children())
    for name in names:
        if name not in children:
            raise ValueError(f'train.freeze: {name!r} is not a module of the model; expected some of '
                             f'{", ".join(children)}')
        children[name].requires_grad_(False)
        children[name].eval()

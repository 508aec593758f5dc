"""The run config `Config` (``[data]``, ``[model]`` and ``[train]`` of one TOML file) and its
``[train]`` table, `TrainConfig`. Importing it loads no torch."""

from __future__ import annotations

from dataclasses import dataclass, field

from hgeo.config import Tables
from hgeo.data.config import DataConfig
from hgeo.models.config import ModelConfig


@dataclass(frozen=True)
class TrainConfig:
    """Optimisation and bookkeeping settings.

    Attributes:
        steps: optimiser steps to run (the run length when `epochs` is 0).
        epochs: when > 0, run this many passes over the training split instead of `steps`.
        batch_size: frames per step (per process under DDP).
        lr: peak AdamW learning rate (reached after warmup).
        min_lr_ratio: cosine floor as a fraction of `lr`.
        weight_decay: AdamW decoupled weight decay.
        warmup_steps: linear warmup from 0 to `lr` over this many steps.
        grad_clip: max global gradient L2 norm; 0 disables clipping.
        seed: seeds Python, NumPy and torch (model init, sampling order).
        amp: bfloat16/float16 autocast on CUDA (ignored on CPU).
        compile: wrap the model in `torch.compile` on CUDA (ignored on CPU).
        log_interval: steps between metric log lines (JSONL / TensorBoard / progress bar).
        eval_interval: steps between evaluations on the eval split; 0 disables in-training eval.
        ckpt_interval: steps between `last.pt` checkpoints (the final step always writes one).
        num_workers: DataLoader worker processes.
        eval_split: split scored during training when `eval_interval` > 0.
        cache_in_memory: keep every loaded training sample in memory (small, deterministic datasets:
            the overfit test; the dataset must not augment randomly).
        drop_views: probability that a training sample loses one random camera view, in its image and
            in its share of the prior alike (`hgeo.data.batch.drop_views`; the missing-view robustness
            experiment). Drawn per step from a generator seeded by (`seed`, step): resume-exact.
        bev_half_turn: probability that a training sample is seen from an ego frame turned by 180
            degrees (`hgeo.data.batch.rotate_half_turn`: GT lanes, camera poses and prior rasters turned,
            images unchanged), the one BEV augmentation that is exact on the symmetric range and keeps
            right-hand traffic. Centerline models only. Drawn per step from a generator seeded by
            (`seed`, step): resume-exact.
        backbone_lr_mult: the image backbone's learning rate is `lr` times this (TopoLogic: 0.1).
        freeze: top-level modules of the model that are not trained (fine-tuning: `backbone`,
            `bev_encoder`, `prior_embed`, `bev_neck`, ...): their parameters get no gradient and no
            optimiser state, and their batch norms keep their running statistics (the modules stay
            in eval mode). A name that is not a module of the model stops the run at start-up.
        frames: train on the first `frames` frames of the train split, in the split's order (the
            few-frame targets of fine-tuning: 10 frames are the first 10 of 30); 0: all of them.
        cpu_mkldnn: use oneDNN (mkldnn) kernels when training on CPU. Off by default: with torch 2.13
            the oneDNN 1x1-convolution weight-gradient kernel corrupts the heap (segfault/abort in
            backward) for the backbone's small feature maps (e.g. 128x72 images).
    """

    steps: int = 1000
    epochs: int = 0
    batch_size: int = 2
    lr: float = 2e-4
    min_lr_ratio: float = 0.01
    weight_decay: float = 1e-2
    warmup_steps: int = 100
    grad_clip: float = 35.0
    seed: int = 0
    amp: bool = False
    compile: bool = False
    log_interval: int = 10
    eval_interval: int = 0
    ckpt_interval: int = 500
    num_workers: int = 0
    eval_split: str = 'val'
    cache_in_memory: bool = False
    drop_views: float = 0.0
    bev_half_turn: float = 0.0
    backbone_lr_mult: float = 1.0
    freeze: tuple[str, ...] = ()
    frames: int = 0
    cpu_mkldnn: bool = False

    def __post_init__(self):
        checks = (
            ('steps', self.steps >= 1 or self.epochs > 0), ('epochs', self.epochs >= 0),
            ('batch_size', self.batch_size >= 1), ('lr', self.lr > 0),
            ('min_lr_ratio', 0 <= self.min_lr_ratio <= 1), ('weight_decay', self.weight_decay >= 0),
            ('warmup_steps', self.warmup_steps >= 0), ('grad_clip', self.grad_clip >= 0),
            ('log_interval', self.log_interval >= 1), ('eval_interval', self.eval_interval >= 0),
            ('ckpt_interval', self.ckpt_interval >= 1), ('num_workers', self.num_workers >= 0),
            ('drop_views', 0.0 <= self.drop_views <= 1.0),
            ('bev_half_turn', 0.0 <= self.bev_half_turn <= 1.0), ('backbone_lr_mult', self.backbone_lr_mult >= 0),
            ('frames', self.frames >= 0), ('freeze', len(set(self.freeze)) == len(self.freeze)),
        )
        for name, ok in checks:
            if not ok:
                raise ValueError(f'train.{name}: invalid value {getattr(self, name)!r}')


@dataclass(frozen=True)
class Config(Tables):
    """A training run: ``[data]``, ``[model]`` and ``[train]`` of one TOML file (`Tables`: ``load``,
    ``from_dict``, and the flat dict a checkpoint stores, ``flat`` / ``from_flat``).

    Attributes:
        data: what the dataset produces, and the BEV grid (``DataConfig``).
        model: the network (``ModelConfig``); its copy of the BEV grid is derived from ``data``
            (``ModelConfig.resolved``: a disagreeing value is an error).
        train: optimisation and bookkeeping (``TrainConfig``).
        source: where it was read from (not compared).
    """

    data: DataConfig = field(default_factory=DataConfig)
    model: ModelConfig = field(default_factory=ModelConfig)
    train: TrainConfig = field(default_factory=TrainConfig)
    source: str = field(default='<defaults>', compare=False)

    def __post_init__(self):
        object.__setattr__(self, 'model', self.model.resolved(self.data))
        if self.train.bev_half_turn and self.model.task != 'centerline':
            raise ValueError(f"train.bev_half_turn: the half-turn augmentation is for centerline models; with "
                             f"model.task = {self.model.task!r} set it to 0.0")
        if self.model.task == 'lanesegment' and self.train.eval_interval:
            raise ValueError("train.eval_interval: the in-training evaluation scores centerline models only; with "
                             "model.task = 'lanesegment' set it to 0 and score checkpoints with "
                             "`hgeo eval --benchmark lanesegment`")

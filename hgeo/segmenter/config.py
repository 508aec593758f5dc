"""Frozen configuration of the perspective segmenter: ``SegmenterConfig(model, train, augment)``.

Read from a TOML file with the tables ``[model]``, ``[train]`` and ``[augment]``
(``configs/segmenter.toml``); unknown keys and values of the wrong type are one-line
``hgeo.config.ConfigError`` naming the file and the dotted key (``hgeo.config.build``). ``flat()`` is
what a checkpoint stores and ``from_flat`` rebuilds it (``hgeo.config.Tables``).
"""

from __future__ import annotations

from dataclasses import dataclass, field

from hgeo.config import Tables
from hgeo.dataformat import CATEGORY_SOURCES, PRIOR_CLASSES

#: output classes of the segmenter, in channel order. The four prior categories come first so that
#: ``SEG_CLASSES.index(c)`` is the channel of prior category ``c``.
SEG_CLASSES = (*PRIOR_CLASSES, "road", "background")

#: semantic class names (``manifest.json`` ``semantic_classes``) that make up each segmenter class;
#: every other semantic class (sky, vehicles, sidewalk, ...) is ``background``.
SEG_SOURCES: dict[str, tuple[str, ...]] = {**{c: CATEGORY_SOURCES[c] for c in PRIOR_CLASSES}, "road": ("road",)}


@dataclass(frozen=True)
class SegModelConfig:
    """``[model]``: the UNet.

    Attributes:
        image_size: (width, height) the camera images are resized to before the network; the
            predicted maps have this size (the prior's IPM scales K to it).
        channels: feature channels per encoder level (full, 1/2, 1/4, ...); the decoder mirrors them.
        blocks: 3x3 conv-BN-ReLU layers per level.
    """

    image_size: tuple[int, int] = (320, 180)
    channels: tuple[int, ...] = (8, 16, 32, 64)
    blocks: int = 2

    def __post_init__(self):
        if len(self.image_size) != 2 or min(self.image_size) < 8:
            raise ValueError(f"model.image_size must be (width, height) >= 8 pixels, got {self.image_size!r}")
        if not self.channels or min(self.channels) < 1:
            raise ValueError(f"model.channels must be positive integers, got {self.channels!r}")
        if self.blocks < 1:
            raise ValueError(f"model.blocks must be >= 1, got {self.blocks}")


@dataclass(frozen=True)
class SegTrainConfig:
    """``[train]``: optimisation.

    Attributes:
        steps: optimiser steps.
        batch_size: camera images per step.
        crop: (width, height) of the random crop each image is cut to for a step (the network is
            fully convolutional: it predicts whole images); ``(0, 0)`` trains on whole images.
        lr: AdamW peak learning rate (cosine decay to ``lr * min_lr_ratio``, linear warm-up).
        min_lr_ratio: final learning rate / ``lr``.
        warmup_steps: linear warm-up steps.
        weight_decay: AdamW weight decay.
        class_weights: cross-entropy weight per class of ``SEG_CLASSES``; empty = ``1 / sqrt(f)``
            of the training pixel frequencies ``f``, normalised to a mean of 1 and capped at
            ``max_class_weight`` (thin classes weigh more).
        max_class_weight: cap of the automatic weights.
        dice_weight: weight of the soft Dice loss beside the cross-entropy (0: not computed;
            ``hgeo.segmenter.losses``).
        lovasz_weight: weight of the Lovász-softmax loss beside the cross-entropy (0: not computed).
        rare_fraction: probability that a batch slot is given to an image holding a pixel of a
            ``rare_classes`` class (drawn uniformly among those images) instead of the next of the
            epoch, its crop placed to contain such a pixel (0: plain epochs, the default).
        rare_classes: the ``SEG_CLASSES`` names ``rare_fraction`` draws for.
        seed: seeds the weights, the batch order and the augmentation.
        threads: torch CPU threads (0: torch's default; on a busy CPU one thread can be the
            fastest).
    """

    steps: int = 1200
    batch_size: int = 8
    crop: tuple[int, int] = (160, 96)
    lr: float = 3e-3
    min_lr_ratio: float = 0.05
    warmup_steps: int = 50
    weight_decay: float = 1e-4
    class_weights: tuple[float, ...] = ()
    max_class_weight: float = 10.0
    dice_weight: float = 0.0
    lovasz_weight: float = 0.0
    rare_fraction: float = 0.0
    rare_classes: tuple[str, ...] = ("stop_line",)
    seed: int = 0
    threads: int = 1

    def __post_init__(self):
        for name in ("steps", "batch_size"):
            if getattr(self, name) < 1:
                raise ValueError(f"train.{name} must be >= 1, got {getattr(self, name)}")
        if len(self.crop) != 2 or min(self.crop) < 0 or (min(self.crop) == 0 < max(self.crop)):
            raise ValueError(f"train.crop must be (width, height) > 0, or (0, 0) for whole images, got {self.crop!r}")
        if self.class_weights and len(self.class_weights) != len(SEG_CLASSES):
            raise ValueError(f"train.class_weights must have {len(SEG_CLASSES)} values ({', '.join(SEG_CLASSES)}), "
                             f"got {len(self.class_weights)}")
        if not self.lr > 0 or not 0 < self.min_lr_ratio <= 1 or self.max_class_weight < 1:
            raise ValueError("train.lr must be > 0, train.min_lr_ratio in (0, 1] and train.max_class_weight >= 1")
        if min(self.dice_weight, self.lovasz_weight) < 0 or not 0 <= self.rare_fraction <= 1:
            raise ValueError(f"train.dice_weight and train.lovasz_weight must be >= 0 and train.rare_fraction in "
                             f"[0, 1], got {self.dice_weight}, {self.lovasz_weight}, {self.rare_fraction}")
        bad = [c for c in self.rare_classes if c not in SEG_CLASSES]
        if bad or not self.rare_classes:
            raise ValueError(f"train.rare_classes must be names of {', '.join(SEG_CLASSES)}, got "
                             f"{list(self.rare_classes)!r}")


@dataclass(frozen=True)
class AugmentConfig:
    """``[augment]``: photometric augmentation of the training images (``hgeo.segmenter.augment``).

    Attributes:
        brightness / contrast / saturation: colour-jitter strengths (factors drawn in ``1 +- s``).
        hue: hue shift range, in [0, 0.5] of a turn.
        noise_std: std of additive Gaussian noise on [0, 1] images (applied with probability 0.5).
        blur_p: probability of a 3x3 Gaussian blur.
        gamma: gamma range ``(lo, hi)``; ``(1, 1)`` disables it.
        hflip: also mirror the image and its label left-right with probability 0.5.
    """

    brightness: float = 0.3
    contrast: float = 0.3
    saturation: float = 0.3
    hue: float = 0.05
    noise_std: float = 0.03
    blur_p: float = 0.2
    gamma: tuple[float, float] = (0.8, 1.25)
    hflip: bool = True

    def __post_init__(self):
        if not 0 <= self.hue <= 0.5:
            raise ValueError(f"augment.hue must be in [0, 0.5], got {self.hue}")
        if min(self.brightness, self.contrast, self.saturation, self.noise_std) < 0 or not 0 <= self.blur_p <= 1:
            raise ValueError("augment strengths must be >= 0 and augment.blur_p in [0, 1]")
        if not 0 < self.gamma[0] <= self.gamma[1]:
            raise ValueError(f"augment.gamma must be (lo, hi) with 0 < lo <= hi, got {self.gamma!r}")


@dataclass(frozen=True)
class SegmenterConfig(Tables):
    """The segmenter's whole configuration.

    Attributes:
        model: the network (``SegModelConfig``).
        train: optimisation (``SegTrainConfig``).
        augment: photometric augmentation (``AugmentConfig``).
        source: where it was read from (not compared).
    """

    model: SegModelConfig = field(default_factory=SegModelConfig)
    train: SegTrainConfig = field(default_factory=SegTrainConfig)
    augment: AugmentConfig = field(default_factory=AugmentConfig)
    source: str = field(default="<defaults>", compare=False)


__all__ = ["SEG_CLASSES", "SEG_SOURCES", "AugmentConfig", "SegModelConfig", "SegTrainConfig", "SegmenterConfig"]

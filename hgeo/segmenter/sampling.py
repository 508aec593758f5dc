"""Training batches of the segmenter: seeded epochs, rare-class slots and random crops.

``Batches`` yields ``(images, labels)`` of ``batch_size`` camera images per step. The images come
from seeded epochs of permutations; with ``train.rare_fraction = f > 0`` every slot is, with
probability ``f``, given instead to an image holding a pixel of a ``train.rare_classes`` class
(uniformly among those images), and its crop is placed so that it contains one of those pixels (a
uniform pick). Whole-image training (``crop = (0, 0)``) makes the same draw an image-sampling
weight. Every draw comes from the one generator, so the same seed gives the same batches; with
``f = 0`` no extra draw is made.
"""

from __future__ import annotations

import numpy as np
import torch

from hgeo.segmenter.config import SEG_CLASSES, SegTrainConfig


def epochs(n: int, batch: int, gen: torch.Generator):
    """Index batches of seeded epochs of permutations of ``range(n)`` (the last short one dropped)."""
    while True:
        perm = torch.randperm(n, generator=gen)
        for i in range(0, n - batch + 1 if n >= batch else 1, batch):
            yield perm[i: i + batch]


def crop(images: np.ndarray, labels: np.ndarray, size: tuple[int, int], gen: torch.Generator,
         anchors: list[tuple[int, int] | None] | None = None):
    """A random ``size = (width, height)`` window of every image and its label (whole images when
    ``size`` is (0, 0) or not smaller than them).

    Args:
        images: (B, h, w, 3) uint8; labels: (B, h, w).
        anchors: per image, a pixel ``(row, col)`` its window must contain, or None.

    Returns:
        the cropped ``(images, labels)``.
    """
    h, w = labels.shape[1:]
    cw, ch = min(size[0] or w, w), min(size[1] or h, h)
    if (cw, ch) == (w, h):
        return images, labels
    x0 = torch.randint(0, w - cw + 1, (len(labels),), generator=gen).tolist()
    y0 = torch.randint(0, h - ch + 1, (len(labels),), generator=gen).tolist()
    for i, a in enumerate(anchors or ()):
        if a is not None:
            r, c = a
            x0[i] = _window(c, cw, w, gen)
            y0[i] = _window(r, ch, h, gen)
    return (np.stack([im[y: y + ch, x: x + cw] for im, x, y in zip(images, x0, y0)]),
            np.stack([lab[y: y + ch, x: x + cw] for lab, x, y in zip(labels, x0, y0)]))


def _window(p: int, size: int, full: int, gen: torch.Generator) -> int:
    """A uniform start of a ``size`` window inside ``[0, full)`` that contains position ``p``."""
    lo, hi = max(0, p - size + 1), min(p, full - size)
    return lo + int(torch.randint(0, hi - lo + 1, (1,), generator=gen))


class Batches:
    """Training batches of in-memory images and labels (see the module docstring).

    Args:
        images: (N, h, w, 3) uint8 RGB.
        labels: (N, h, w) uint8 ``SEG_CLASSES`` indices.
        cfg: ``batch_size``, ``crop``, ``rare_fraction``, ``rare_classes``.
        gen: the seeded generator every draw comes from.

    Attributes:
        rare: indices of the images holding a pixel of a rare class.
    """

    def __init__(self, images: np.ndarray, labels: np.ndarray, cfg: SegTrainConfig, gen: torch.Generator):
        if labels.shape != images.shape[:3]:
            raise ValueError(f"images must be (N, h, w, 3) and labels (N, h, w), got {images.shape} and {labels.shape}")
        self.images, self.labels, self.cfg, self.gen = images, labels, cfg, gen
        self._epochs = epochs(len(labels), cfg.batch_size, gen)
        rare_ids = np.array([SEG_CLASSES.index(c) for c in cfg.rare_classes])
        self.rare = np.flatnonzero(np.isin(labels, rare_ids).any(axis=(1, 2))) if cfg.rare_fraction > 0 else \
            np.zeros(0, np.int64)
        self._rare_ids = rare_ids

    def indices(self) -> tuple[np.ndarray, list[tuple[int, int] | None]]:
        """The next batch's image indices and, per slot, the rare pixel its crop must contain (or None)."""
        idx = next(self._epochs).numpy().copy()
        anchors: list[tuple[int, int] | None] = [None] * len(idx)
        if self.cfg.rare_fraction > 0 and len(self.rare):
            swap = (torch.rand(len(idx), generator=self.gen) < self.cfg.rare_fraction).tolist()
            for i in (i for i, s in enumerate(swap) if s):
                idx[i] = self.rare[int(torch.randint(0, len(self.rare), (1,), generator=self.gen))]
                rows, cols = np.nonzero(np.isin(self.labels[idx[i]], self._rare_ids))
                j = int(torch.randint(0, len(rows), (1,), generator=self.gen))
                anchors[i] = (int(rows[j]), int(cols[j]))
        return idx, anchors

    def __next__(self) -> tuple[np.ndarray, np.ndarray]:
        """``(images (B, ch, cw, 3) uint8, labels (B, ch, cw) uint8)`` of the next step."""
        idx, anchors = self.indices()
        return crop(self.images[idx], self.labels[idx], self.cfg.crop, self.gen, anchors)

    def __iter__(self):
        return self


__all__ = ["Batches", "crop", "epochs"]

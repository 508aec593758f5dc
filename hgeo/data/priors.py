"""Perspective road-structure maps from rendered semantic images, and a seeded segmenter-noise model.

``semantic_to_onehot`` turns a ``semantic/{CAM}/{ts}.png`` into one-hot maps over the prior
categories (``PriorConfig.classes``), reading class ids by name from ``manifest.json``.

``degrade`` imitates a real segmenter (e.g. Mask2Former) on those maps, with every random draw
made once per call from a seeded generator and then scaled by one ``strength`` in [0, 1]
(common random numbers, so IoU falls smoothly as strength grows):

- boundary jitter: a smooth random displacement field (up to ``JITTER * max(h, w)`` pixels);
- erosion or dilation: per class, a random sign and a kernel up to ``MORPH`` pixels;
- dropped blobs: connected components vanish with probability ``DROP * strength``;
- class confusion: components move to another class with probability ``CONFUSE * strength``;
- spurious blobs: a thresholded smooth noise field adds false positives, adding
  ``SPURIOUS * strength`` times the class's own area in that image (the highest values of the
  field), so false positives scale with the class, as a segmenter's do, vanish as the strength
  goes to 0, and the IoU is continuous in the strength.

``degrade_to_target`` bisects the strength so the mean IoU over the classes present in the
frame (all cameras together) lands near ``target_miou``.
"""

from __future__ import annotations

import hashlib
from functools import lru_cache

import cv2
import numpy as np

from hgeo.data.config import CATEGORY_SOURCES, PriorConfig

JITTER = 0.012
MORPH = 4
DROP = 0.5
CONFUSE = 0.3
SPURIOUS = 0.5


def category_ids(classes: tuple[str, ...], semantic_classes: dict[str, int]) -> list[list[int]]:
    """Semantic class ids per prior category: every listed source name the manifest has. Missing
    categories get ``[]`` (an all-zero map)."""
    return [[semantic_classes[n] for n in CATEGORY_SOURCES[c] if n in semantic_classes] for c in classes]


def semantic_to_onehot(sem: np.ndarray, ids: list[list[int]]) -> np.ndarray:
    """(h, w) uint8 class ids -> (C, h, w) bool, one channel per category."""
    return np.stack([np.isin(sem, i) if i else np.zeros(sem.shape, bool) for i in ids])


def frame_seed(seed: int, *token: str) -> int:
    """A stable 63-bit seed from a base seed and strings (e.g. split, segment, timestamp, camera)."""
    h = hashlib.blake2b("/".join([str(seed), *token]).encode(), digest_size=8).digest()
    return int.from_bytes(h, "little") >> 1


def _smooth_noise(rng: np.random.Generator, h: int, w: int, cells: int = 8) -> np.ndarray:
    g = rng.standard_normal((cells, max(2, round(cells * w / h)))).astype(np.float32)
    return cv2.resize(g, (w, h), interpolation=cv2.INTER_CUBIC)


class _Draws:
    """The random numbers of one degradation of one (C, h, w) map, reused for every strength."""

    def __init__(self, onehot: np.ndarray, rng: np.random.Generator):
        C, h, w = onehot.shape
        self.dx, self.dy = _smooth_noise(rng, h, w), _smooth_noise(rng, h, w)
        self.morph_sign = rng.choice([-1, 1], size=C)
        self.spur = _smooth_noise(rng, h, w, cells=24)
        self.spur_cls = rng.integers(0, C, size=1)[0]
        self.comps = []
        for c in range(C):
            n, lab = cv2.connectedComponents(onehot[c].astype(np.uint8), connectivity=8)
            self.comps.append((n, lab, rng.random(n), rng.random(n), rng.integers(0, max(C - 1, 1), size=n)))


@lru_cache(maxsize=8)
def _pixel_grid(h: int, w: int) -> tuple[np.ndarray, np.ndarray]:
    """(gx, gy) (h, w) float32 pixel coordinates, built once per image size (read-only)."""
    gx, gy = np.meshgrid(np.arange(w, dtype=np.float32), np.arange(h, dtype=np.float32))
    gx.flags.writeable = gy.flags.writeable = False
    return gx, gy


def _apply(onehot: np.ndarray, d: _Draws, s: float) -> np.ndarray:
    C, h, w = onehot.shape
    out = np.zeros_like(onehot)
    for c in range(C):
        n, lab, u_drop, u_conf, tgt = d.comps[c]
        if n <= 1:
            continue
        keep = u_drop >= DROP * s
        conf = (u_conf < CONFUSE * s) & keep & (C > 1)
        keep[0] = conf[0] = False
        out[c] |= keep[lab] & ~conf[lab]
        if conf.any():
            dest = tgt + (tgt >= c)  # another class, never c
            for k in np.nonzero(conf)[0]:
                out[dest[k]] |= lab == k
    amp = s * JITTER * max(h, w)
    if amp > 0:
        gx, gy = _pixel_grid(h, w)
        mx, my = gx + amp * d.dx, gy + amp * d.dy
        out = np.stack([cv2.remap(o.astype(np.uint8), mx, my, cv2.INTER_NEAREST) > 0 for o in out])
    r = round(s * MORPH)
    if r > 0:
        k = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * r + 1, 2 * r + 1))
        out = np.stack([(cv2.dilate if d.morph_sign[c] > 0 else cv2.erode)(o.astype(np.uint8), k) > 0
                        for c, o in enumerate(out)])
    n_spur = min(int(SPURIOUS * s * onehot[d.spur_cls].sum()), h * w - 1)
    if n_spur > 0:  # the n_spur highest cells of the field: zero area at strength 0, growing with it
        thr = np.partition(d.spur.ravel(), h * w - n_spur)[h * w - n_spur]
        out[d.spur_cls] |= d.spur >= thr
    return out


def degrade(onehot: np.ndarray, strength: float, seed: int) -> np.ndarray:
    """Degrade (C, h, w) bool maps with the given strength in [0, 1]; deterministic in ``seed``."""
    if onehot.ndim != 3:
        raise ValueError(f"onehot must be (C, h, w), got {onehot.shape}")
    return _apply(onehot.astype(bool), _Draws(onehot.astype(bool), np.random.default_rng(seed)), float(strength))


def miou(pred: np.ndarray, gt: np.ndarray) -> float:
    """Mean IoU over the channels (axis -3 of (..., C, h, w)) whose ground truth is non-empty; 1.0 if none."""
    ax = tuple(i for i in range(pred.ndim) if i != pred.ndim - 3)
    inter = (pred & gt).sum(axis=ax)
    union = (pred | gt).sum(axis=ax)
    present = gt.sum(axis=ax) > 0
    return float(np.mean(inter[present] / np.maximum(union[present], 1))) if present.any() else 1.0


def degrade_to_target(maps: list[np.ndarray], target_miou: float, seeds: list[int],
                      iters: int = 12, strength: float | None = None) -> tuple[list[np.ndarray], float]:
    """Degrade every camera's (C, h, w) map with one strength chosen by bisection so that the mean
    IoU over all cameras is close to ``target_miou``. Returns (maps, strength).

    ``strength``: the strength an earlier call returned for the same maps, target and seeds; the maps
    are then degraded once with it (the same result as the bisection, without its up to ``iters + 1``
    degradations)."""
    if target_miou >= 1.0:
        return [m.astype(bool) for m in maps], 0.0
    gt = [m.astype(bool) for m in maps]
    draws = [_Draws(m, np.random.default_rng(s)) for m, s in zip(gt, seeds)]

    def run(s):
        return [_apply(m, d, s) for m, d in zip(gt, draws)]

    if strength is not None:
        return run(strength), strength
    stacked = np.stack(gt)
    lo, hi = 0.0, 1.0
    best = run(hi)
    if miou(np.stack(best), stacked) >= target_miou:
        return best, hi
    best_s = hi
    for _ in range(iters):
        mid = 0.5 * (lo + hi)
        out = run(mid)
        if miou(np.stack(out), stacked) > target_miou:
            lo = mid
        else:
            hi, best, best_s = mid, out, mid
    return best, best_s


def perspective_maps(sems: list[np.ndarray], prior: PriorConfig, semantic_classes: dict[str, int],
                     token: tuple[str, ...] = (), strengths: dict | None = None) -> np.ndarray:
    """Semantic images of the six cameras -> (6, C, h, w) float32 maps per ``prior.source``.

    ``strengths``: a dict that keeps the ``noisy`` prior's bisected strength of each frame (keyed by
    ``token``, the target and the seeds), so that the next call for the frame degrades once instead of
    bisecting again; the maps are the same either way."""
    ids = category_ids(prior.classes, semantic_classes)
    maps = [semantic_to_onehot(s, ids) for s in sems]
    if prior.source == "noisy":
        seeds = [frame_seed(prior.seed, *token, str(k)) for k in range(len(maps))]
        key = (tuple(token), prior.target_miou, tuple(seeds), tuple(m.shape for m in maps))
        known = None if strengths is None else strengths.get(key)
        maps, strength = degrade_to_target(maps, prior.target_miou, seeds, strength=known)
        if strengths is not None:
            strengths[key] = strength
    elif prior.source == "none":
        maps = [np.zeros_like(m) for m in maps]
    return np.stack(maps).astype(np.float32)


__all__ = ["category_ids", "degrade", "degrade_to_target", "frame_seed", "miou", "perspective_maps",
           "semantic_to_onehot"]

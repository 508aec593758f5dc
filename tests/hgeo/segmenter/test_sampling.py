"""Training batches (``hgeo.segmenter.sampling``): rare-class slots and crops, seeded."""

import numpy as np
import torch

from hgeo.segmenter.config import SEG_CLASSES, SegTrainConfig
from hgeo.segmenter.sampling import Batches, crop

STOP = SEG_CLASSES.index("stop_line")
ROAD = SEG_CLASSES.index("road")


def _data(n: int = 20, h: int = 36, w: int = 64):
    """``n`` images of road; images 3 and 11 hold a 2-pixel-tall stop line near one corner."""
    rng = np.random.default_rng(0)
    images = rng.integers(0, 255, (n, h, w, 3), dtype=np.uint8)
    labels = np.full((n, h, w), ROAD, np.uint8)
    labels[3, 1:3, 2:9] = STOP
    labels[11, h - 3: h - 1, w - 12: w - 2] = STOP
    return images, labels


def _draws(cfg: SegTrainConfig, steps: int, seed: int = 0):
    images, labels = _data()
    batches = Batches(images, labels, cfg, torch.Generator().manual_seed(seed))
    return [next(batches) for _ in range(steps)]


def _stop_share(draws) -> float:
    return float(np.mean([(lab == STOP).any() for _, lab in draws for lab in lab]))


def test_rare_fraction_puts_stop_lines_in_that_share_of_crops():
    plain = SegTrainConfig(batch_size=4, crop=(16, 12))
    rare = SegTrainConfig(batch_size=4, crop=(16, 12), rare_fraction=0.5)
    p, r = _draws(plain, 50), _draws(rare, 50)
    assert _stop_share(p) < 0.1  # 2 of 20 images, and a small crop mostly misses the line
    assert 0.35 < _stop_share(r) < 0.75  # every swapped slot holds one
    assert all(im.shape == (4, 12, 16, 3) and lab.shape == (4, 12, 16) for im, lab in r)
    # crops keep image and label aligned
    images, labels = _data()
    for im, lab in r[:5]:
        for a, b in zip(im, lab):
            hits = [(i, y, x) for i in range(len(images)) for y in range(36 - 11) for x in range(64 - 15)
                    if np.array_equal(images[i, y: y + 12, x: x + 16], a)]
            assert len(hits) == 1 and np.array_equal(labels[hits[0][0], hits[0][1]: hits[0][1] + 12,
                                                            hits[0][2]: hits[0][2] + 16], b)


def test_same_seed_same_batches_and_zero_fraction_draws_nothing_extra():
    cfg = SegTrainConfig(batch_size=4, crop=(16, 12), rare_fraction=0.5)
    a, b, c = _draws(cfg, 10), _draws(cfg, 10), _draws(cfg, 10, seed=1)
    assert all(np.array_equal(x[0], y[0]) and np.array_equal(x[1], y[1]) for x, y in zip(a, b))
    assert not all(np.array_equal(x[0], y[0]) for x, y in zip(a, c))
    # rare_fraction = 0: the plain epochs and crops, draw for draw
    gen = torch.Generator().manual_seed(0)
    images, labels = _data()
    plain = Batches(images, labels, SegTrainConfig(batch_size=4, crop=(16, 12)), gen)
    got = [next(plain) for _ in range(3)]
    ref = torch.Generator().manual_seed(0)
    perm = torch.randperm(20, generator=ref)
    want = []
    for k in range(3):
        idx = perm[4 * k: 4 * k + 4].numpy()
        want.append(crop(images[idx], labels[idx], (16, 12), ref))
    assert all(np.array_equal(g[0], w[0]) and np.array_equal(g[1], w[1]) for g, w in zip(got, want))


def test_whole_images_make_it_an_image_weight():
    cfg = SegTrainConfig(batch_size=4, crop=(0, 0), rare_fraction=0.5)
    draws = _draws(cfg, 40)
    assert all(lab.shape == (4, 36, 64) for _, lab in draws)
    assert 0.35 < _stop_share(draws) < 0.75  # 2 of 20 images (10 %) drawn in about half the slots


def test_anchored_crop_contains_its_pixel():
    images, labels = _data()
    gen = torch.Generator().manual_seed(0)
    for r, c in ((0, 0), (35, 63), (17, 40)):
        lab = labels[:1].copy()
        lab[0, r, c] = STOP
        for _ in range(5):
            _, out = crop(images[:1], lab, (10, 8), gen, [(r, c)])
            assert (out == STOP).any()

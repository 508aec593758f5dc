import numpy as np
import pytest

from hgeo.data import PriorConfig
from hgeo.data import priors as P
from hgeo.data.priors import degrade, degrade_to_target, perspective_maps


def _maps(seed: int, k: int = 3) -> list[np.ndarray]:
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(k):
        m = np.zeros((2, 48, 80), bool)
        y, x = rng.integers(5, 20), rng.integers(5, 40)
        m[0, y:y + 12, x:x + 30] = True
        m[1, 30:36, 4:70] = True
        out.append(m)
    return out


def test_degrade_deterministic():
    m = np.zeros((2, 40, 60), bool)
    m[0, 10:20, 10:50] = True
    m[1, 30:35, 5:25] = True
    assert np.array_equal(degrade(m, 0.5, 3), degrade(m, 0.5, 3))
    assert np.array_equal(degrade(m, 0.0, 3), m)


def test_a_known_strength_gives_the_bisected_maps_with_one_degradation(monkeypatch):
    maps, seeds = _maps(0), [11, 12, 13]
    calls = []
    apply = P._apply
    monkeypatch.setattr(P, "_apply", lambda *a: calls.append(1) or apply(*a))
    searched, s = degrade_to_target(maps, 0.6, seeds)
    assert len(calls) > len(maps) * 5 and 0.0 < s < 1.0  # the bisection ran
    calls.clear()
    again, s2 = degrade_to_target(maps, 0.6, seeds, strength=s)
    assert s2 == s and len(calls) == len(maps)  # one degradation per camera
    assert all(np.array_equal(a, b) for a, b in zip(searched, again))


def test_perspective_maps_keep_the_strength_per_frame_with_the_same_output():
    sems = [np.where(m[0], 1, np.where(m[1], 2, 0)).astype(np.uint8) for m in _maps(1)]
    classes = {"lane_divider_solid": 1, "road_boundary": 2}
    prior = PriorConfig(source="noisy", classes=("divider", "road_boundary"), target_miou=0.7)
    fresh = perspective_maps(sems, prior, classes, ("train", "s", "1"))
    kept: dict = {}
    first = perspective_maps(sems, prior, classes, ("train", "s", "1"), kept)
    second = perspective_maps(sems, prior, classes, ("train", "s", "1"), kept)
    other = perspective_maps(sems, prior, classes, ("train", "s", "2"), kept)
    assert len(kept) == 2  # one strength per frame
    assert np.array_equal(fresh, first) and np.array_equal(first, second)
    assert np.array_equal(other, perspective_maps(sems, prior, classes, ("train", "s", "2")))


def test_pixel_grid_is_built_once_and_read_only():
    gx, gy = P._pixel_grid(4, 6)
    assert P._pixel_grid(4, 6)[0] is gx and gx.shape == gy.shape == (4, 6)
    assert gx[0].tolist() == list(range(6)) and gy[:, 0].tolist() == list(range(4))
    with pytest.raises(ValueError):
        gx[0, 0] = 1.0

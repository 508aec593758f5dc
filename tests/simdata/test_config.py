"""Scene presets: every preset loads, sampling is deterministic, bad presets give clear errors."""

import json
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from simdata.config import (
    FAMILIES,
    SCENES_DIR,
    Choice,
    ConfigError,
    Range,
    SceneConfig,
    load_scene,
    sample_segment,
)

PRESETS = sorted(p.stem for p in SCENES_DIR.glob("*.toml"))


def test_there_is_a_preset_per_family():
    assert set(FAMILIES) | {"default", "tiny"} <= set(PRESETS)


@pytest.mark.parametrize("name", PRESETS)
def test_preset_loads_and_samples(name):
    cfg = load_scene(name)
    assert isinstance(cfg, SceneConfig) and cfg.name == name
    params = sample_segment(cfg, np.random.default_rng(0))
    assert params.family in cfg.families.options
    assert cfg.road.lanes.low <= params.road.lanes <= cfg.road.lanes.high
    json.dumps(params.to_dict())


def test_family_preset_samples_its_family():
    for family in FAMILIES:
        cfg = load_scene(family)
        assert cfg.family == family and cfg.families.options == (family,)


def test_load_by_path_equals_load_by_name():
    assert load_scene(SCENES_DIR / "tiny.toml") == load_scene("tiny")


def test_sampling_is_deterministic():
    cfg = load_scene("default")
    a = [sample_segment(cfg, np.random.default_rng(s)) for s in range(20)]
    b = [sample_segment(cfg, np.random.default_rng(s)) for s in range(20)]
    assert a == b
    assert [p.to_dict() for p in a] == [p.to_dict() for p in b]
    assert len({p.seed for p in a}) == 20


def test_mixture_covers_all_families():
    cfg = load_scene("default")
    rng = np.random.default_rng(1)
    assert {sample_segment(cfg, rng).family for _ in range(300)} == set(FAMILIES)


def test_tiny_is_small_and_fixed():
    cfg = load_scene("tiny")
    p = sample_segment(cfg, np.random.default_rng(3))
    assert p.family == "crossroad" and p.road.lanes == 1 and p.road.junction == "traffic_light"
    assert p.road.crosswalks and cfg.frames.count <= 8 and cfg.frames.hz == 2.0
    assert cfg.rig.image_size == (1600, 900)
    assert cfg.render.enabled is True and cfg.render.resolution_scale == 0.25  # renders, at 400 x 225


@given(st.integers(1, 6), st.integers(0, 5), st.integers(0, 2**32 - 1))
def test_integer_range_samples_within_bounds(low, span, seed):
    r = Range(low, low + span, integer=True)
    values = {r.sample(np.random.default_rng(seed + k)) for k in range(8)}
    assert all(isinstance(v, int) and low <= v <= low + span for v in values)


def test_choice_respects_zero_weights():
    c = Choice(("a", "b"), (0.0, 1.0))
    rng = np.random.default_rng(0)
    assert {c.sample(rng) for _ in range(50)} == {"b"}


# ----------------------------------------------------------------------------- bad presets


def _load(tmp_path: Path, text: str):
    path = tmp_path / "bad.toml"
    path.write_text(text)
    return load_scene(path)


@pytest.mark.parametrize("text, key, expected", [
    ('[road]\nlane_width = "wide"\n', "road.lane_width", 'expected a number or [min, max] in [2.5, 5.0], got "wide"'),
    ('[road]\nlanes = [1, 9]\n', "road.lanes[1]", "expected an integer or [min, max] in [1, 6], got 9"),
    ('[road]\nlanes = 1.5\n', "road.lanes", "expected an integer"),
    ('[road]\nspeed = [20.0, 10.0]\n', "road.speed", "min <= max"),
    ('[road]\nlength = [100, 200, 300]\n', "road.length", "[min, max]"),
    ('[road]\njunction = "stop_sign"\n', "road.junction", 'one of traffic_light, priority, right_before_left'),
    ('[road]\ncrosswalks = 2\n', "road.crosswalks", "probability in [0, 1], got 2"),
    ('[scene]\nfamily = "spaghetti"\n', "scene.family", 'got "spaghetti"'),
    ('[scene]\nfamily = "mixture"\n[mixture]\nspaghetti = 1\n', "mixture", 'got "spaghetti"'),
    ('[scene]\nfamily = "mixture"\n[mixture]\ngrid = -1\n', "mixture.grid", "a weight >= 0"),
    ('[scene]\nfamily = "grid"\n[mixture]\ngrid = 1\n', "mixture", "only allowed with"),
    ('[curve]\nradius = [5, 10]\n', "curve.radius[0]", "in [15.0, 2000.0], got 5"),
    ('[frames]\ncount = 0\n', "frames.count", "in [1, 1000]"),
    ('[frames]\nhz = 3.0\n', "frames.hz", "whole number of 0.1 s simulation steps"),
    ('[frames]\nhz = 0.7\n', "frames.hz", "whole number of 0.1 s simulation steps"),
    ('[rig]\nimage_size = [1600]\n', "rig.image_size", "[width, height]"),
    ('[render]\nenabled = "yes"\n', "render.enabled", "true or false"),
    ('road = 3\n', "road", "expected a table"),
])
def test_bad_preset_names_file_key_and_expectation(tmp_path, text, key, expected):
    with pytest.raises(ConfigError) as err:
        _load(tmp_path, text)
    message = str(err.value)
    assert "bad.toml" in message and f" {key}: " in message and expected in message, message


@pytest.mark.parametrize("text, key", [('[road]\nlanez = 2\n', "road.lanez"), ('[rood]\nlanes = 2\n', "rood")])
def test_unknown_keys_name_file_key_and_the_known_keys(tmp_path, text, key):
    with pytest.raises(ConfigError, match=rf"bad\.toml: unknown key {key} \(known: [a-z_, ]+\)$"):
        _load(tmp_path, text)


def test_toml_syntax_error(tmp_path):
    with pytest.raises(ConfigError, match=r"bad\.toml: invalid TOML"):
        _load(tmp_path, "[road\nlanes = 2\n")


def test_missing_file_lists_presets():
    with pytest.raises(ConfigError, match=r"no-such-scene\.toml: no such scene file \(presets: .*tiny"):
        load_scene("no-such-scene")


def test_config_error_is_a_value_error():
    assert issubclass(ConfigError, ValueError)


def test_annotation_lane_instances_switch(tmp_path):
    from simdata.config import LANE_INSTANCE_RULES
    from simdata.roadmap.instances import LANE_INSTANCE_RULES as ROADMAP_RULES

    assert LANE_INSTANCE_RULES == ROADMAP_RULES
    assert load_scene("default").annotation.lane_instances == "merged"
    assert load_scene("straight").annotation.lane_instances == "merged"  # the default when the table is absent
    assert _load(tmp_path, '[annotation]\nlane_instances = "sumo"\n').annotation.lane_instances == "sumo"
    with pytest.raises(ConfigError, match=r'bad\.toml: annotation\.lane_instances: expected one of merged, sumo'):
        _load(tmp_path, '[annotation]\nlane_instances = "joined"\n')

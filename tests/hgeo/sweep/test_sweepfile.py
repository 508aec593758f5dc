"""Sweep files: every mistake is one line naming the file, the key and what was expected; the shipped
sweeps load and every value they set passes simdata's scene reader."""

from __future__ import annotations

import re

import pytest

from hgeo.sweep.overrides import apply
from hgeo.sweep.prepare import scene_text
from hgeo.sweep.sweepfile import EVAL_KEYS, SWEEP_DIR, SweepError, load_sweep
from simdata.config import load_scene

from .conftest import HEAD, write_sweep

GOOD = 'key = "traffic.vehicles"\nvalues = [0, 8]\n'


def _error(tmp_path, factor: str, head: str = HEAD) -> str:
    path = write_sweep(tmp_path, 'bad', factor, head)
    with pytest.raises(SweepError) as info:
        load_sweep(path)
    message = str(info.value)
    assert '\n' not in message and message.startswith(str(path))
    return message


def test_a_good_file(tmp_path):
    sweep = load_sweep(write_sweep(tmp_path, 'good', GOOD))
    assert sweep.name == 'good' and sweep.segments == 2 and sweep.set_names == ('v0', 'v1')
    assert sweep.factor.axis == (0.0, 8.0) and sweep.factor.evaluation is None
    assert sweep.scene_overrides(1) == {'render.enabled': False, 'traffic.vehicles': 8}


@pytest.mark.parametrize('factor, head_change, expected', [
    (GOOD, ('segments = 2', 'segments = 0'), r'sweep\.segments: expected an integer >= 1, got 0'),
    (GOOD, ('seed = 5', 'seed = "x"'), r"sweep\.seed: expected an integer >= 0, got 'x'"),
    (GOOD, ('base = "tiny"', 'base = "nowhere"'), r"sweep\.base: expected a scene file or a preset name .*got 'nowhere'"),
    (GOOD, ('seed = 5', 'seed = 5\ncolour = 1'), r'sweep\.colour: unknown key \(expected one of'),
    (GOOD, ('"render.enabled" = false', '"traffic.vehicles" = 3'),
     r'sweep\.set\."traffic\.vehicles": expected a key the factor does not set'),
    ('values = [0, 8]\n', None, r'sweep\.factor\.key: expected a dotted scene key'),
    ('key = "traffic.vehicles"\nvalues = []\n', None, r'sweep\.factor\.values: expected a non-empty list'),
    ('key = "traffic.vehicles"\nvalues = [4, 4]\n', None, r'sweep\.factor\.values\[1\]: expected distinct values'),
    ('key = ["rig.calibration_yaw_deg", "rig.calibration_lever_arm_m"]\nvalues = [[0, 0], [1]]\n', None,
     r'sweep\.factor\.values\[1\]: expected a list of 2 values'),
    ('key = "appearance.look"\nvalues = ["plain", "randomised"]\n', None,
     r'sweep\.factor\.axis: expected a list of 2 numbers'),
    ('key = "traffic.vehicles"\nvalues = [0, 8]\naxis = [1]\n', None, r'sweep\.factor\.axis: expected a list of 2 numbers'),
    ('key = "traffic.vehicles"\nvalues = [0, 8]\nunits = "m"\n', None, r'sweep\.factor\.units: unknown key'),
    ('key = ["eval.drop_cameras", "traffic.vehicles"]\nvalues = [[0, 0]]\n', None,
     r'sweep\.factor\.key: expected one evaluation key alone'),
    ('key = "eval.colour"\nvalues = [1]\n', None, r'sweep\.factor\.key: expected one evaluation key alone'),
    ('key = "eval.drop_cameras"\nvalues = [0, 7]\n', None,
     r'sweep\.factor\.values\[1\]: expected a number of cameras in \[0, 6\]'),
    ('key = "eval.prior_miou"\nvalues = [1.0, 0.0]\n', None, r'sweep\.factor\.values\[1\]: expected a target mIoU in \(0, 1\]'),
    ('key = "eval.oracle_noise"\nvalues = [-1.0]\n', None, r'sweep\.factor\.values\[0\]: expected metres >= 0'),
])
def test_one_line_errors(tmp_path, factor, head_change, expected):
    head = HEAD.replace(*head_change) if head_change else HEAD
    assert re.search(expected, _error(tmp_path, factor, head))


def test_missing_file_and_bad_toml(tmp_path):
    with pytest.raises(SweepError, match='no such config file'):
        load_sweep(tmp_path / 'none.toml')
    bad = tmp_path / 'syntax.toml'
    bad.write_text('[sweep\n')
    with pytest.raises(SweepError, match=r'syntax\.toml: invalid TOML'):
        load_sweep(bad)


def test_overrides_make_tables_and_copy():
    base = {'road': {'lanes': 1}}
    out = apply(base, {'road.lanes': 3, 'rig.image_size': [64, 36]})
    assert out == {'road': {'lanes': 3}, 'rig': {'image_size': [64, 36]}} and base == {'road': {'lanes': 1}}
    with pytest.raises(ValueError, match=r'road\.lanes\.x: road\.lanes is a value, not a table'):
        apply(base, {'road.lanes.x': 1})


SHIPPED = sorted(SWEEP_DIR.glob('*.toml'))


def test_the_shipped_sweeps_cover_the_factors():
    keys = {k for p in SHIPPED for k in load_sweep(p).factor.keys}
    for key in ('traffic.vehicles', 'road.lanes', 'curve.radius', 'appearance.haze', 'appearance.hour',
                'appearance.wet', 'appearance.paint_wear', 'rig.calibration_yaw_deg', 'render.resolution_scale',
                *EVAL_KEYS):
        assert key in keys, key


@pytest.mark.parametrize('path', SHIPPED, ids=[p.stem for p in SHIPPED])
def test_shipped_sweep_values_pass_the_scene_reader(path, tmp_path):
    sweep = load_sweep(path)
    for i in range(len(sweep.factor.values)):
        scene = tmp_path / f'v{i}.toml'
        scene.write_text(scene_text(sweep, i))
        load_scene(scene)

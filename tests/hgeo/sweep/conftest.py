"""Tiny sweeps, prepared once per test module with the real pipeline (SUMO; Mitsuba where images are needed)."""

from __future__ import annotations

from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[3]
#: the `tiny` crossroad, ground truth only, 2 segments x 2 frames
HEAD = """[sweep]
name = "{name}"
base = "tiny"
segments = 2
frames = 2
seed = 5

[sweep.set]
"render.enabled" = false
"""


def write_sweep(folder: Path, name: str, factor: str, head: str = HEAD) -> Path:
    """A sweep file `folder/name.toml`: `head` (the tiny base) and the `[sweep.factor]` body `factor`."""
    path = folder / f'{name}.toml'
    path.write_text(head.format(name=name) + '\n[sweep.factor]\n' + factor)
    return path


@pytest.fixture(scope='module')
def sweep_dir(tmp_path_factory) -> Path:
    pytest.importorskip('libsumo')
    return tmp_path_factory.mktemp('sweeps')

"""Shared fixtures: one small dataset generated with the real pipeline (SUMO, no mocks)."""

from pathlib import Path

import pytest

from simdata.generate import GenerateJob, generate


def make_dataset(out: Path, *, scene: str = "tiny", segments: int = 2, frames: int = 4, seed: int = 7,
                 split: str = "val", workers: int = 1) -> Path:
    job = GenerateJob(scene=scene, out=out, split=split, frames=frames, segments=segments, seed=seed,
                      workers=workers, render=False)
    generate(job, progress=False)
    return out


#: the `tiny` crossroad with rendering on; `render` is the `[render]` table body (plus an optional `[rig]`)
_RENDERED_TINY = """[scene]
name = "tiny_rendered"
family = "crossroad"
[road]
lanes = 1
lane_width = 3.5
speed = 10.0
junction = "traffic_light"
crosswalks = true
length = 100.0
[traffic]
vehicles = 4
"""


def rendered_tiny_preset(path: Path, render: str) -> Path:
    """Write the tiny rendered preset to ``path``; ``render`` holds its ``[render]`` / ``[rig]`` tables."""
    path.write_text(_RENDERED_TINY + render)
    return path


@pytest.fixture(scope="package")
def tiny_dataset(tmp_path_factory) -> Path:
    """A val split of the `tiny` preset: 2 segments x 4 frames."""
    return make_dataset(tmp_path_factory.mktemp("tiny") / "data")

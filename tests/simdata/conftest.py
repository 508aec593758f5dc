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


@pytest.fixture(scope="session")
def tiny_dataset(tmp_path_factory) -> Path:
    """A val split of the `tiny` preset: 2 segments x 4 frames."""
    return make_dataset(tmp_path_factory.mktemp("tiny") / "data")

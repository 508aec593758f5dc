"""A `simdata generate` run's inputs (`GenerateJob`) and the per-segment identities derived from them.

A segment's seed comes from (run seed, split, segment index) and nothing else, so the bytes
written do not depend on the number of workers, the backend or the order segments finish in.
"""

from __future__ import annotations

import hashlib
import os
from dataclasses import dataclass, field
from pathlib import Path

from simdata.layout import DEFAULT_SUBSET
from simdata.safe_paths import check_name

SPLITS = ("train", "val", "test")
BACKENDS = ("process", "ray")
#: first timestamp of segment 0, microseconds (2020-09-13); segments are 1000 s apart
BASE_TIMESTAMP_US = 1_600_000_000_000_000
SEGMENT_SPACING_US = 1_000_000_000


class GenerateError(RuntimeError):
    """A segment could not be generated; the message names the segment and the cause."""


@dataclass(frozen=True)
class GenerateJob:
    """One `simdata generate` run.

    Attributes:
        scene: a preset name (``scenes/<name>.toml``) or the path of a preset file.
        out: output root (OpenLane-V2 ``DATA`` folder).
        split: train, val or test.
        frames: frames per segment; ``None`` takes the preset's ``frames.count``.
        segments: number of segments.
        seed: run seed.
        workers: worker processes (1 = one worker process; the result does not depend on it).
        render: render camera images when the preset's ``render.enabled`` is on (``--no-render``
            turns it off).
        subset: subset name in the data_dict / collection file names.
        resume: keep segments already on disk that were made from the same inputs (after an
            interrupt or crash) instead of generating them again.
        backend: ``process`` (``workers`` local processes) or ``ray`` (one Ray task per segment).
        ray_address: Ray cluster to join (``auto``, ``ray://host:port``); None starts a local Ray.
        only_segment: build just this segment index (to reproduce a failure); the manifest keeps
            the other segments it already records.
        overwrite: replace a split that ``manifest.json`` records as made from another preset or
            seed (otherwise refused), and remove what the split's folder holds that is not part
            of this run (segment folders it does not make, leftovers of killed runs).
        sets: scene overrides ``{dotted key: value}`` (``--set road.lanes=2``), applied to the
            preset's tables before they are read (``simdata.config.load_scene``).
    """

    scene: str
    out: Path
    split: str
    frames: int | None
    segments: int
    seed: int
    workers: int = 1
    render: bool = True
    subset: str = DEFAULT_SUBSET
    resume: bool = False
    backend: str = "process"
    ray_address: str | None = None
    only_segment: int | None = None
    overwrite: bool = False
    sets: dict = field(default_factory=dict)

    @property
    def indices(self) -> list[int]:
        return [self.only_segment] if self.only_segment is not None else list(range(self.segments))

    @property
    def render_threads(self) -> int:
        """drjit threads per worker: the machine's cores shared among the workers (1 per Ray task)."""
        return 1 if self.backend == "ray" else max(1, (os.cpu_count() or 1) // self.workers)

    def __post_init__(self):
        if self.backend not in BACKENDS:
            raise ValueError(f"--backend: expected one of {BACKENDS}, got {self.backend!r}")
        if self.split not in SPLITS:
            raise ValueError(f"--split: expected one of {SPLITS}, got {self.split!r}")
        check_name(self.subset, "name", "--subset")  # it becomes part of file names under --out
        for name in ("frames", "segments", "workers"):
            if getattr(self, name) is not None and getattr(self, name) < 1:
                raise ValueError(f"--{name}: expected an integer >= 1, got {getattr(self, name)}")
        if self.overwrite and (self.resume or self.only_segment is not None):
            raise ValueError("--overwrite: replaces the whole split; it cannot be combined with "
                             f"{'--resume' if self.resume else '--only-segment'}")
        if self.only_segment is not None and not 0 <= self.only_segment < self.segments:
            raise ValueError(f"--only-segment: expected a segment index in [0, {self.segments - 1}] "
                             f"(--segments {self.segments}), got {self.only_segment}")


def segment_seed(seed: int, split: str, index: int) -> int:
    """A 32-bit seed for one segment, from the run seed, the split and the index only."""
    digest = hashlib.sha256(f"{seed}/{split}/{index}".encode()).digest()
    return int.from_bytes(digest[:4], "little") & 0x7FFFFFFF


def segment_id(index: int) -> str:
    return f"{index:05d}"

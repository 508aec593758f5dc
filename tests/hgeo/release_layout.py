"""A "release-shaped" copy of a synthetic dataset: exactly the files the official OpenLane-V2 release has.

The release's files (OpenDriveLab/OpenLane-V2 ``data/README.md``, "Hierarchy"; the devkit's
``collect`` reads ``info/{ts}.json`` through the ``data_dict``, the lane-segment ``collect`` the
``-ls.json`` and, with ``with_sd_map``, ``sdmap.json``)::

    {split}/{segment}/image/{camera}/{timestamp}.jpg
    {split}/{segment}/info/{timestamp}.json
    {split}/{segment}/info/{timestamp}-ls.json     subset_A only (the "Map Element Bucket")
    {split}/{segment}/sdmap.json                   subset_A only (the SD map)
    data_dict_{subset}.json                        {split: {segment: [frames]}}
    data_dict_{subset}_{split}.pkl                 the devkit's preprocess.py collection of the two above

Nothing else: no ``manifest.json``, ``semantic/``, ``depth/``, ``bev/``, ``prior/``, ``sumo/``,
``segment.json``, palette or ``_lanesegnet`` collections.
"""

from __future__ import annotations

import re
import shutil
from pathlib import Path

#: per subset, whether its segments ship the lane-segment frames (-ls.json) and sdmap.json
SEGMENT_EXTRAS = {"subset_A": True, "subset_B": False}


def release_patterns(subset: str) -> list[re.Pattern]:
    """The relative paths a release of ``subset`` may hold, as full-match patterns."""
    seg = r"[^/]+/[^/]+"
    pats = [rf"{seg}/image/[^/]+/\d+\.jpg", rf"{seg}/info/\d+\.json", rf"data_dict_{subset}\.json",
            rf"data_dict_{subset}_[^_/]+\.pkl"]
    if SEGMENT_EXTRAS[subset]:
        pats += [rf"{seg}/info/\d+-ls\.json", rf"{seg}/sdmap\.json"]
    return [re.compile(p) for p in pats]


def is_release_file(rel: str, subset: str) -> bool:
    return any(p.fullmatch(rel) for p in release_patterns(subset))


def release_copy(src: Path, dst: Path, subset: str) -> Path:
    """Copy the files of ``src`` (a dataset ``simdata generate --subset SUBSET`` wrote) that the official
    release of ``subset`` has into ``dst``, and nothing else; returns ``dst``."""
    src, dst = Path(src), Path(dst)
    copied = 0
    for path in sorted(src.rglob("*")):
        rel = path.relative_to(src).as_posix()
        if path.is_file() and is_release_file(rel, subset):
            (dst / rel).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(path, dst / rel)
            copied += 1
    if not (dst / f"data_dict_{subset}.json").exists():
        raise FileNotFoundError(f"{src} has no data_dict_{subset}.json: not a {subset} dataset")
    return dst


def files_of(root: Path) -> list[str]:
    """Every file under ``root``, relative, sorted."""
    return sorted(p.relative_to(root).as_posix() for p in Path(root).rglob("*") if p.is_file())

"""hgeo's reader of the dataset format `simdata generate` writes, and its one way to write files.

Every path, file and raster hgeo reads from a dataset folder is named here, so the rest of
`hgeo` never reaches into `simdata`'s generator or renderer. Beneath it sit the format's public
modules, which need neither SUMO nor the render extra:

* `simdata.layout`: where each file of the OpenLane-V2 layout lies;
* `simdata.files`: the one atomic write (temp file + rename) and JSON reading;
* `simdata.bev_raster`: the BEV road-structure raster (``bev/{ts}.png``) and its grid.

It reads the official release layout too, which has only ``info/*.json``, the images and the
``data_dict_*`` files (no ``manifest.json``, ``semantic/``, ``depth/`` or ``bev/``):

* `read_index`: the frames of a dataset and its subset, from the ``data_dict_{subset}.json``
  present, else from the collections ``data_dict_{subset}_{split}.pkl``;
* `frame_cameras`: a frame's camera list, from its JSON's ``sensor`` table, the front camera
  (``CAM_FRONT`` / ``ring_front_center``: traffic-element boxes are in its pixels) first;
* `semantic_classes`: the rendered labels' class table of ``manifest.json``, or None without one.

Depth PNGs (``depth/{CAM}/{ts}.png``) are uint16 millimetres, 0 = no hit (``docs/rendering.md``).
"""

from __future__ import annotations

import json
import re
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from simdata.bev_raster import CHANNELS, X_RANGE, Y_RANGE, raster_resolution, rasterize, read_bev
from simdata.files import atomic_write, atomic_write_json, read_json
from simdata.layout import (
    DEFAULT_SUBSET,
    DEPTH_SCALE,
    MANIFEST,
    bev_path,
    camera_path,
    data_dict_path,
    info_path,
    ls_info_path,
    png16_to_depth,
    prior_path,
    segment_dir,
)
from simdata.safe_paths import check_name

#: the BEV crop, (x_half, y_half) metres: x in [-51.2, 51.2] (forward), y in [-25.6, 25.6] (left)
BEV_RANGE = (X_RANGE[1], Y_RANGE[1])
#: the road-structure categories of the BEV raster, in its channel order: the prior's default
#: classes, what a learned segmenter predicts (its first four outputs)
PRIOR_CLASSES = CHANNELS
#: every prior category -> the semantic class names (``manifest.json`` ``semantic_classes``) that make it up
CATEGORY_SOURCES: dict[str, tuple[str, ...]] = {
    "divider": ("lane_divider_dashed", "lane_divider_solid"),
    "divider_dashed": ("lane_divider_dashed",),
    "divider_solid": ("lane_divider_solid",),
    "road_boundary": ("road_boundary",),
    "ped_crossing": ("ped_crossing",),
    "stop_line": ("stop_line",),
}
#: the front camera of each OpenLane-V2 subset (subset_B: nuScenes, subset_A: Argoverse 2)
FRONT_CAMERAS = ("CAM_FRONT", "ring_front_center")
#: index files of the official repository that name no subset of their own
EXAMPLE_INDEXES = ("data_dict_sample.json", "data_dict_example.json")
_COLLECTION = re.compile(r"data_dict_(?P<subset>.+)_(?P<split>[^_]+)\.pkl")

def read_depth(seg_dir: Path, timestamp: str, camera: str) -> np.ndarray | None:
    """(h, w) float32 z-depth in metres of one camera of one frame; None when the file is missing."""
    path = camera_path(seg_dir, "depth", timestamp, camera)
    png = cv2.imread(str(path), cv2.IMREAD_UNCHANGED) if path.exists() else None  # the release has no depth/
    return None if png is None else png16_to_depth(png)


class DatasetError(ValueError):
    """A dataset folder that cannot be read as the OpenLane-V2 layout; one line naming the file."""


@dataclass(frozen=True)
class DataIndex:
    """The frames of one subset of a dataset folder.

    Attributes:
        path: the file they were read from (``data_dict_{subset}.json``, or the first collection
            ``data_dict_{subset}_{split}.pkl`` where there is no JSON index).
        subset: the subset name (``subset_A``, ``subset_B`` or what ``simdata generate --subset`` named).
        splits: ``{split: {segment: [frame file name, ...]}}``, as the JSON index holds them.
    """

    path: Path
    subset: str
    splits: dict

    def split(self, name: str) -> dict:
        """``{segment: [frames]}`` of split ``name`` (``DatasetError`` naming the file when absent)."""
        if name not in self.splits:
            raise DatasetError(f"split {name!r} not in {self.path} (it has {', '.join(sorted(self.splits)) or 'no split'})")
        return self.splits[name]


def subsets(root: Path | str) -> dict[str, list[Path]]:
    """``{subset: [its index files]}`` of the ``data_dict_*`` files in ``root`` (JSON first)."""
    root = Path(root)
    out: dict[str, list[Path]] = {}
    for p in sorted(root.glob("data_dict_*.json")):
        if p.name not in EXAMPLE_INDEXES:
            out.setdefault(p.stem[len("data_dict_"):], []).append(p)
    for p in sorted(root.glob("data_dict_*.pkl")):
        m = _COLLECTION.fullmatch(p.name)
        if m and m["split"] not in ("ls", "lanesegnet", "sd"):  # the lane-segment / SD-map collections
            out.setdefault(m["subset"], []).append(p)
    return out


def read_index(root: Path | str, subset: str = "") -> DataIndex:
    """The frame index of ``root``: of ``subset``, or of the one subset whose ``data_dict_*`` files are there.

    Raises:
        DatasetError: no such folder, no index, several subsets and none chosen (``data.subset``,
            ``--subset``), or an unreadable index; one line naming the file.
    """
    root = Path(root)
    if not root.is_dir():
        raise DatasetError(f"no such dataset directory {root}")
    found = subsets(root)
    if subset:
        if subset not in found:
            raise DatasetError(f"{root} has no data_dict_{subset}.json or data_dict_{subset}_{{split}}.pkl "
                               f"(subsets there: {', '.join(sorted(found)) or 'none'})")
    elif len(found) == 1:
        subset = next(iter(found))
    elif not found:
        raise DatasetError(f"{root} has no data_dict_*.json or data_dict_*_{{split}}.pkl "
                           "(expected a dataset in the OpenLane-V2 layout)")
    else:
        raise DatasetError(f"{root} holds the subsets {', '.join(sorted(found))}: pick one with data.subset "
                           "(or --subset)")
    files = found[subset]
    if files[0].suffix == ".json":
        splits = read_json_index(files[0])
    else:
        splits = _index_of_collections(files)
    for split, segments in splits.items():  # names become paths: none may leave the root
        check_name(split, "split name", files[0])
        if not isinstance(segments, dict):
            raise DatasetError(f"{files[0]}: split {split!r} must map segment ids to frame lists, "
                               f"got {type(segments).__name__}")
        for seg, frames in segments.items():
            check_name(seg, "segment id", files[0])
            if not isinstance(frames, list):
                raise DatasetError(f"{files[0]}: segment {seg!r} must list its frames, got {type(frames).__name__}")
            for f in frames:
                check_name(str(f).removesuffix(".json"), f"frame name in segment {seg}", files[0])
    return DataIndex(files[0], subset, splits)


def read_json_index(path: Path) -> dict:
    """``{split: {segment: [frames]}}`` of a ``data_dict_{subset}.json``."""
    try:
        index = json.loads(Path(path).read_text())
    except (OSError, ValueError) as e:
        raise DatasetError(f"cannot read {path}: {' '.join(str(e).split())}") from None
    if not isinstance(index, dict):
        raise DatasetError(f"{path}: expected {{split: {{segment: [frames]}}}}, got {type(index).__name__}")
    return index


def _index_of_collections(paths: list[Path]) -> dict:
    """The JSON index's form, rebuilt from the keys ``(split, segment, timestamp)`` of collections."""
    from simdata.safe_pickle import load

    out: dict = {}
    for p in paths:
        try:
            frames = load(p, "collection")
        except (OSError, ValueError) as e:
            raise DatasetError(' '.join(str(e).split())) from None
        if not isinstance(frames, dict):
            raise DatasetError(f"{p}: expected {{(split, segment, timestamp): frame}}, got {type(frames).__name__}")
        for key in frames:
            if not (isinstance(key, tuple) and len(key) == 3):
                raise DatasetError(f"{p}: keys must be (split, segment_id, timestamp), got {key!r}")
            split, seg, ts = (str(k) for k in key)
            out.setdefault(split, {}).setdefault(seg, []).append(f"{ts}.json")
    return out


def frame_cameras(meta: dict, source: Path | str = "frame JSON") -> tuple[str, ...]:
    """The cameras of a frame JSON's ``sensor`` table, front camera (`FRONT_CAMERAS`) first, the
    others in the table's order.

    Raises:
        DatasetError: no ``sensor`` table, or one without a camera; naming ``source``.
    """
    sensor = meta.get("sensor") if isinstance(meta, dict) else None
    if not isinstance(sensor, dict) or not sensor:
        raise DatasetError(f"{source}: key 'sensor' must be a table {{camera: {{image_path, extrinsic, intrinsic}}}}")
    names = [check_name(str(k), "camera name (key of sensor)", source) for k in sensor]  # they become paths
    front = next((c for c in FRONT_CAMERAS if c in sensor), names[0])
    return (front, *(c for c in names if c != front))


def split_cameras(root: Path | str, split: str, subset: str = "") -> tuple[str, ...]:
    """`frame_cameras` of the first frame (segment and frame sorted) of ``split``; ``()`` when it has none."""
    index = read_index(root, subset)
    segments = index.split(split)
    for seg in sorted(segments):
        for frame in sorted(segments[seg]):
            path = info_path(segment_dir(root, split, seg), Path(str(frame)).stem)
            try:
                meta = json.loads(path.read_text())
            except (OSError, ValueError) as e:
                raise DatasetError(f"cannot read {path}: {' '.join(str(e).split())}") from None
            return frame_cameras(meta, path)
    return ()


def semantic_classes(root: Path | str) -> dict[str, int] | None:
    """``manifest.json``'s ``semantic_classes`` (``{name: id}`` of the rendered labels), or None when
    the dataset has no ``manifest.json`` (the official release: no rendered labels either) or its
    manifest no such table (generated without rendering).

    Raises:
        DatasetError: a manifest that cannot be read, or a table that is not ``{name: id}``.
    """
    path = Path(root) / MANIFEST
    if not path.exists():
        return None
    try:
        table = json.loads(path.read_text()).get("semantic_classes")
    except (OSError, ValueError, AttributeError) as e:
        raise DatasetError(f"cannot read {path}: {' '.join(str(e).split())}") from None
    if not table:
        return None
    try:
        return {str(k): int(v) for k, v in dict(table).items()}
    except (TypeError, ValueError):
        raise DatasetError(f"{path}: key 'semantic_classes' must be a table {{name: id}} of the semantic/ "
                           "labels") from None


__all__ = ["BEV_RANGE", "CATEGORY_SOURCES", "DEFAULT_SUBSET", "DEPTH_SCALE", "FRONT_CAMERAS", "PRIOR_CLASSES", "X_RANGE", "Y_RANGE", "DataIndex", "DatasetError",
           "atomic_write", "atomic_write_json", "bev_path", "camera_path", "data_dict_path", "frame_cameras",
           "info_path", "ls_info_path", "png16_to_depth", "prior_path", "raster_resolution", "rasterize", "read_bev",
           "read_depth", "read_index", "read_json", "read_json_index", "segment_dir", "semantic_classes", "split_cameras",
           "subsets"]

"""Every path of the OpenLane-V2 layout `simdata generate` writes, in one place.

Layout (``DATA`` is ``--out``)::

    DATA/{split}/{segment}/info/{ts}.json          centerline benchmark frame
    DATA/{split}/{segment}/info/{ts}-ls.json       lane-segment benchmark frame
    DATA/{split}/{segment}/image/{CAM}/{ts}.jpg    rendered RGB (when rendering)
    DATA/{split}/{segment}/semantic/{CAM}/{ts}.png semantic class ids (uint8)
    DATA/{split}/{segment}/depth/{CAM}/{ts}.png    camera z in millimetres (uint16: `depth_to_png16`)
    DATA/{split}/{segment}/bev/{ts}.png            BEV road-structure raster (`simdata.bev_raster`)
    DATA/{split}/{segment}/prior/{ts}.npz          IPM prior cache (written by `hgeo prior`)
    DATA/{split}/{segment}/prior/{key}/{ts}.npz    IPM prior cache of one prior config (`hgeo experiment
                                                   prepare`); `prior/` is not part of the segment's record
    DATA/{split}/{segment}/sumo/                   the SUMO network and routes of the segment
    DATA/{split}/{segment}/segment.json            the segment's inputs (seed, sampled parameters)
    DATA/{split}/{segment}/sdmap.json              SD map: road / cross_walk / side_walk polylines (`simdata.sdmap`)
    DATA/data_dict_{subset}.json                   {split: {segment: ["<ts>.json", ...]}}
    DATA/data_dict_{subset}_{split}.pkl            official collection, centerline
    DATA/data_dict_{subset}_{split}_lanesegnet.pkl collection of the -ls.json files
    DATA/manifest.json                             how it was made, the sha256 of every file

Functions inside a segment take the segment folder (``seg_dir``): a segment is assembled in a
temporary folder and renamed into place, so the same functions name its files before and after.
Names that come from files (split, segment, timestamp) are checked by `simdata.safe_paths`
before they reach these functions.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

DEFAULT_SUBSET = "subset_B"
MANIFEST = "manifest.json"
#: per-segment record (inputs and frame count), written last before the segment is renamed into place
SEGMENT_RECORD = "segment.json"
#: the SD map of a segment, where the OpenLane-V2 release keeps it
SDMAP = "sdmap.json"
#: the folder of a segment where hgeo caches its IPM priors: derived data, left out of the segment's
#: checksums (`simdata.manifest.file_checksums`), so a cache never invalidates a finished segment
PRIOR_DIR = "prior"
#: the rendered camera products: (folder, file extension)
CAMERA_PRODUCTS = {"rgb": ("image", ".jpg"), "semantic": ("semantic", ".png"), "depth": ("depth", ".png")}
DEPTH_SCALE = 1000.0  # depth PNG units per metre
DEPTH_MAX = 65535


def depth_to_png16(depth: np.ndarray) -> np.ndarray:
    """Metres (float, 0 = no hit) -> uint16 millimetres (0 = no hit, saturating)."""
    mm = np.rint(np.nan_to_num(depth, nan=0.0) * DEPTH_SCALE)
    return np.clip(mm, 0, DEPTH_MAX).astype(np.uint16)


def png16_to_depth(png: np.ndarray) -> np.ndarray:
    """(h, w) uint16 millimetres -> float32 metres (0 stays 0: no hit)."""
    return png.astype(np.float32) / DEPTH_SCALE


def segment_dir(root: Path | str, split: str, segment: str) -> Path:
    """``root/{split}/{segment}``."""
    return Path(root) / split / segment


def info_path(seg_dir: Path | str, timestamp: int | str) -> Path:
    """The centerline-benchmark frame JSON ``info/{ts}.json``."""
    return Path(seg_dir) / "info" / f"{timestamp}.json"


def ls_info_path(seg_dir: Path | str, timestamp: int | str) -> Path:
    """The lane-segment-benchmark frame JSON ``info/{ts}-ls.json``."""
    return Path(seg_dir) / "info" / f"{timestamp}-ls.json"


def info_paths(seg_dir: Path | str, timestamp: int | str) -> tuple[Path, Path]:
    """(centerline JSON, lane-segment JSON) of one frame."""
    return info_path(seg_dir, timestamp), ls_info_path(seg_dir, timestamp)


def camera_path(seg_dir: Path | str, product: str, timestamp: int | str, camera: str) -> Path:
    """``{image|semantic|depth}/{CAM}/{ts}.{jpg|png}``; ``product`` is a key of `CAMERA_PRODUCTS`."""
    folder, ext = CAMERA_PRODUCTS[product]
    return Path(seg_dir) / folder / camera / f"{timestamp}{ext}"


def camera_paths(seg_dir: Path | str, timestamp: int | str, camera: str) -> dict[str, Path]:
    """{product: path} of one camera's rendered images of one frame."""
    return {product: camera_path(seg_dir, product, timestamp, camera) for product in CAMERA_PRODUCTS}


def image_path(split: str, segment: str, timestamp: int | str, camera: str) -> str:
    """The frame JSON's ``sensor.{CAM}.image_path``: the RGB image relative to the data root."""
    return f"{split}/{segment}/image/{camera}/{timestamp}.jpg"


def bev_path(seg_dir: Path | str, timestamp: int | str) -> Path:
    """The BEV road-structure raster ``bev/{ts}.png``."""
    return Path(seg_dir) / "bev" / f"{timestamp}.png"


def prior_path(seg_dir: Path | str, timestamp: int | str, key: str = "") -> Path:
    """The IPM prior cache ``prior/{ts}.npz``, or with ``key`` (a prior config's cache key)
    ``prior/{key}/{ts}.npz``: one file per prior config, so that several coexist."""
    folder = Path(seg_dir) / PRIOR_DIR
    return (folder / key if key else folder) / f"{timestamp}.npz"


def sumo_dir(seg_dir: Path | str) -> Path:
    """The segment's SUMO network and routes."""
    return Path(seg_dir) / "sumo"


def sdmap_path(seg_dir: Path | str) -> Path:
    """The release's SD map ``sdmap.json`` of a segment (global frame, see `simdata.sdmap`)."""
    return Path(seg_dir) / SDMAP


def segment_record_path(seg_dir: Path | str) -> Path:
    return Path(seg_dir) / SEGMENT_RECORD


def manifest_path(root: Path | str) -> Path:
    return Path(root) / MANIFEST


def data_dict_path(root: Path | str, subset: str = DEFAULT_SUBSET) -> Path:
    """``data_dict_{subset}.json``: {split: {segment: [frame file names]}}."""
    return Path(root) / f"data_dict_{subset}.json"


def collection_path(root: Path | str, split: str, subset: str = DEFAULT_SUBSET, lanesegment: bool = False) -> Path:
    """The official collected ``.pkl`` of a split (``_lanesegnet`` for the lane-segment benchmark)."""
    suffix = "_lanesegnet" if lanesegment else ""
    return Path(root) / f"data_dict_{subset}_{split}{suffix}.pkl"

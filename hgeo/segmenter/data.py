"""Training and evaluation images of the segmenter: every camera of every frame of a split.

The frames come from the dataset's ``data_dict_*`` index, the cameras from each frame JSON's
``sensor`` table (so any rig works), the RGB image from its ``image_path`` and the label from
``{split}/{seg}/semantic/{CAM}/{ts}.png``, whose ids ``label_lut`` maps onto ``SEG_CLASSES`` by
the names in ``manifest.json`` ``semantic_classes``. Images are resized to the model's input size
(area interpolation), labels with nearest-neighbour, and held in memory as uint8.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from hgeo.segmenter.config import SEG_CLASSES, SEG_SOURCES
from simdata.safe_paths import check_name, inside

BACKGROUND = SEG_CLASSES.index("background")


class SegDataError(ValueError):
    """A dataset the segmenter cannot read; one line naming the file and what was expected."""


def label_lut(semantic_classes: dict[str, int]) -> np.ndarray:
    """(256,) uint8 lookup: semantic id -> ``SEG_CLASSES`` index (unlisted ids: background).

    A class takes every source name of it the manifest has.
    """
    lut = np.full(256, BACKGROUND, np.uint8)
    for k, cls in enumerate(SEG_CLASSES):
        for n in SEG_SOURCES.get(cls, ()):
            if n in semantic_classes:
                lut[int(semantic_classes[n])] = k
    return lut


def data_index(root: Path, subset: str = "") -> tuple[Path, dict]:
    """(path, ``{split: {segment: [frame, ...]}}``) of the dataset's ``data_dict_{subset}`` index
    (``hgeo.dataformat.read_index``: the one subset present when ``subset`` is empty)."""
    from hgeo.dataformat import read_index

    if not Path(root).is_dir():
        raise SegDataError(f"--data: no such directory {root}")
    try:
        index = read_index(root, subset)
    except ValueError as e:
        raise SegDataError(" ".join(str(e).split())) from None
    return index.path, index.splits


def frame_tokens(root: Path, split: str) -> list[tuple[str, str, str]]:
    """``(split, segment, timestamp)`` of every frame of ``split``, sorted."""
    path, index = data_index(root)
    if split not in index:
        raise SegDataError(f"--split {split}: not in {path} (it has {', '.join(sorted(index)) or 'no split'})")
    check_name(split, "split name", path)
    out = []
    for seg, frames in sorted(index[split].items()):
        check_name(seg, "segment id", path)
        for f in sorted(frames):
            ts = Path(str(f)).stem
            check_name(ts, f"frame name in segment {seg}", path)
            out.append((split, seg, ts))
    return out


def read_frame(root: Path, token: tuple[str, str, str]) -> dict:
    """The frame JSON ``{split}/{seg}/info/{ts}.json``."""
    path = Path(root) / token[0] / token[1] / "info" / f"{token[2]}.json"
    try:
        meta = json.loads(path.read_text())
    except (OSError, ValueError) as e:
        raise SegDataError(f"cannot read {path}: {' '.join(str(e).split())}") from None
    if not isinstance(meta.get("sensor"), dict) or not meta["sensor"]:
        raise SegDataError(f"{path}: no 'sensor' table of cameras")
    return meta


def read_image(root: Path, meta: dict, cam: str, source) -> np.ndarray:
    """(h, w, 3) uint8 RGB of camera ``cam`` at its size on disk."""
    path = inside(root, meta["sensor"][cam]["image_path"], f"sensor.{cam}.image_path", source)
    img = cv2.imread(str(path), cv2.IMREAD_COLOR)
    if img is None:
        raise SegDataError(f"{path}: missing or not an image")
    return cv2.cvtColor(img, cv2.COLOR_BGR2RGB)


def manifest_classes(root: Path) -> dict[str, int]:
    path = Path(root) / "manifest.json"
    try:
        classes = json.loads(path.read_text()).get("semantic_classes")
    except (OSError, ValueError) as e:
        raise SegDataError(f"cannot read {path}: {' '.join(str(e).split())} "
                           "(the labels' class names come from its semantic_classes)") from None
    if not isinstance(classes, dict) or not classes:
        raise SegDataError(f"{path}: no semantic_classes table (expected {{name: id}} of the semantic/ labels)")
    return classes


@dataclass
class SegImages:
    """Images and labels of one split, in memory.

    Attributes:
        images: (N, h, w, 3) uint8 RGB at the model's input size.
        labels: (N, h, w) uint8 ``SEG_CLASSES`` indices.
        names: ``split/segment/timestamp/CAM`` per image.
    """

    images: np.ndarray
    labels: np.ndarray
    names: list[str]


def load_split(root: Path, split: str, size: tuple[int, int], max_frames: int | None = None) -> SegImages:
    """Every camera image and its label of ``split``, resized to ``size = (width, height)``."""
    root = Path(root)
    tokens = frame_tokens(root, split)[:max_frames]
    lut = label_lut(manifest_classes(root))
    if not tokens:
        raise SegDataError(f"{root}: split {split} has no frames")
    images, labels, names = [], [], []
    for token in tokens:
        meta = read_frame(root, token)
        source = root / token[0] / token[1] / "info" / f"{token[2]}.json"
        for cam in sorted(meta["sensor"]):
            sem_path = root / token[0] / token[1] / "semantic" / cam / f"{token[2]}.png"
            sem = cv2.imread(str(sem_path), cv2.IMREAD_UNCHANGED)
            if sem is None:
                raise SegDataError(f"{sem_path} missing: the segmenter trains on rendered semantic labels "
                                   "(generate the data with rendering)")
            sem = sem[..., 0] if sem.ndim == 3 else sem
            img = read_image(root, meta, cam, source)
            images.append(cv2.resize(img, size, interpolation=cv2.INTER_AREA))
            labels.append(cv2.resize(lut[sem], size, interpolation=cv2.INTER_NEAREST))
            names.append("/".join((*token, cam)))
    return SegImages(np.stack(images), np.stack(labels), names)


def class_frequencies(labels: np.ndarray) -> np.ndarray:
    """(K,) pixel fraction of every ``SEG_CLASSES`` class in ``labels``."""
    counts = np.bincount(labels.reshape(-1), minlength=len(SEG_CLASSES)).astype(np.float64)
    return counts / max(counts.sum(), 1.0)


__all__ = ["SegDataError", "SegImages", "class_frequencies", "data_index", "frame_tokens", "label_lut",
           "load_split", "manifest_classes", "read_frame", "read_image"]

"""Segmenter checkpoints: ``{"kind", "model", "config", "step", "classes", "class_weights", "git_revision"}``.

Written atomically with ``torch.save`` and read with ``hgeo.checkpoint_file.load_checkpoint``
(``weights_only=True``: tensors, containers, numbers and strings, no code runs). Nothing
time-dependent is stored, so the same data, config and seed give the same bytes. The thin-class
training keys (``LEVER_KEYS``) are stored only when they differ from their defaults, so a
checkpoint trained without them has the bytes it had before they existed.
``checkpoint_sha256`` is the file's hash, part of the learned prior's cache key.
"""

from __future__ import annotations

import hashlib
import io
import os
from functools import lru_cache
from pathlib import Path

import torch

from hgeo.checkpoint_file import git_revision, load_checkpoint
from hgeo.dataformat import atomic_write
from hgeo.segmenter.config import SEG_CLASSES, SegmenterConfig
from hgeo.segmenter.model import UNet

KIND = "hgeo-segmenter"
#: config keys left out of a checkpoint while at their defaults (``from_flat`` restores them)
LEVER_KEYS = ("train.dice_weight", "train.lovasz_weight", "train.rare_fraction", "train.rare_classes")


class SegCheckpointError(ValueError):
    """A file that is not a readable segmenter checkpoint; one line naming it."""


def save(path: Path, model: torch.nn.Module, cfg: SegmenterConfig, step: int, class_weights: list[float]) -> None:
    """Atomically write a segmenter checkpoint to ``path``."""
    flat, default = cfg.flat(), SegmenterConfig().flat()
    config = {k: v for k, v in flat.items() if k not in LEVER_KEYS or v != default[k]}
    state = {"kind": KIND, "model": model.state_dict(), "config": config, "step": int(step),
             "classes": list(SEG_CLASSES), "class_weights": [float(w) for w in class_weights],
             "git_revision": git_revision()}
    buf = io.BytesIO()
    torch.save(state, buf)
    atomic_write(Path(path), buf.getvalue())


def load(path) -> tuple[torch.nn.Module, SegmenterConfig, dict]:
    """``(model in eval mode, config, raw state)`` of the checkpoint at ``path``.

    Raises:
        SegCheckpointError: no file, not a weights_only checkpoint, or not a segmenter's (one line).
    """
    path = Path(path)
    if not path.is_file():
        raise SegCheckpointError(f"no segmenter checkpoint at {path}")
    try:
        state = load_checkpoint(path)
    except ValueError as e:
        raise SegCheckpointError(str(e)) from None
    except Exception as e:  # noqa: BLE001 - whatever else torch.load raises, the file is not a checkpoint
        raise SegCheckpointError(f"{path} is not a segmenter checkpoint ({type(e).__name__})") from None
    if state.get("kind") != KIND:
        raise SegCheckpointError(f"{path} is not a segmenter checkpoint (kind {state.get('kind')!r}, "
                                 f"expected {KIND!r}: written by hgeo segmenter train)")
    if list(state.get("classes", ())) != list(SEG_CLASSES):
        raise SegCheckpointError(f"{path}: classes {state.get('classes')!r}, expected {list(SEG_CLASSES)!r}")
    cfg = SegmenterConfig.from_flat(state["config"], f"{path} config")
    model = UNet(cfg.model)
    try:
        model.load_state_dict(state["model"])
    except (RuntimeError, KeyError, TypeError) as e:
        raise SegCheckpointError(f"{path}: weights do not fit the model its config describes "
                                 f"({' '.join(str(e).split())[:160]})") from None
    return model.eval(), cfg, state


@lru_cache(maxsize=16)
def _sha256(path: str, mtime_ns: int, size: int) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def checkpoint_sha256(path) -> str:
    """Hex sha256 of the file at ``path`` (memoised on its path, mtime and size)."""
    st = os.stat(path)
    return _sha256(os.path.abspath(path), st.st_mtime_ns, st.st_size)


__all__ = ["KIND", "SegCheckpointError", "checkpoint_sha256", "load", "save"]

"""``LaneSegmentDataset``: frames of the lane-segment benchmark as torch samples.

The cameras and the prior are read as ``OpenLaneDataset`` reads them; the annotation is the
``info/{ts}-ls.json`` one, taken from the split's lane-segment collection
``data_dict_{subset}_{split}_lanesegnet.pkl`` when the folder has it (one read for the split, as
the devkit's collector wrote it) and from the ``-ls.json`` file of each frame otherwise. A sample
holds ``OpenLaneDataset``'s camera and prior fields (``images``, ``intrinsics``, ``ego_SE3_cam``,
``prior_cams``, ``prior_bev``, ``token``, ``image_hw``) and ``hgeo.data.segments.segment_targets``:
``segments (n, 3, 10, 3)`` (centerline, left, right; lane segments first, then the pedestrian
crossings as segments of category 1), ``segment_labels``, ``left_types``, ``right_types`` and
``topology_lsls (n, n)``; at most ``data.max_lanes`` segments. ``collate_segments`` batches them.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import torch

from hgeo.data.dataset import OpenLaneDataset
from hgeo.data.segments import segment_targets
from hgeo.dataformat import DatasetError

CENTERLINE_KEYS = ("lanes", "te_boxes", "te_labels", "topology_ll", "topology_lt")


class LaneSegmentDataset(OpenLaneDataset):
    """Lane-segment frames of one split (arguments as ``OpenLaneDataset``).

    Attributes:
        collection: the lane-segment collection read, or None (the ``-ls.json`` files are read).

    Raises:
        DatasetError: as ``OpenLaneDataset``; an unreadable collection or ``-ls.json``, naming the file.
    """

    def __init__(self, root, split: str, cfg=None, subset: str | None = None, with_images: bool = True):
        super().__init__(root, split, cfg, subset, with_images)
        path = self.root / f"data_dict_{self.subset}_{split}_lanesegnet.pkl"
        self.collection: Path | None = path if path.exists() else None
        self._frames: dict | None = None

    def ls_path(self, idx: int) -> Path:
        split, seg, ts = self.tokens[idx]
        return self.root / split / seg / "info" / f"{ts}-ls.json"

    def _collected(self) -> dict:
        if self._frames is None:
            from simdata.safe_pickle import load
            try:
                frames = load(self.collection, "lane-segment collection")
            except (OSError, ValueError) as e:
                raise DatasetError(" ".join(str(e).split())) from None
            if not isinstance(frames, dict):
                raise DatasetError(f"{self.collection}: expected {{(split, segment, timestamp): frame}}")
            self._frames = {tuple(str(k) for k in key): v for key, v in frames.items()}
        return self._frames

    def annotation(self, idx: int) -> tuple[dict, Path]:
        """(the frame's ``-ls.json`` annotation, the file it came from)."""
        token = self.tokens[idx]
        if self.collection is not None:
            frame = self._collected().get(token)
            if frame is None:
                raise DatasetError(f"{self.collection}: no frame {token}")
            return frame.get("annotation") or {}, self.collection
        path = self.ls_path(idx)
        try:
            return json.loads(path.read_text()).get("annotation") or {}, path
        except (OSError, ValueError) as e:
            raise DatasetError(f"cannot read {path}: {' '.join(str(e).split())}") from None

    def __getitem__(self, idx: int) -> dict:
        sample = {k: v for k, v in super().__getitem__(idx).items() if k not in CENTERLINE_KEYS}
        ann, source = self.annotation(idx)
        try:
            targets = segment_targets(ann, self.cfg.max_lanes)
        except (KeyError, TypeError, ValueError) as e:
            raise DatasetError(f"{source}: frame {'/'.join(self.tokens[idx])}: {e}") from None
        return sample | {k: torch.from_numpy(np.ascontiguousarray(v)) for k, v in targets.items()}


__all__ = ["LaneSegmentDataset"]

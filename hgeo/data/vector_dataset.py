"""``VectorMapDataset``: frames of the vector-map benchmark as torch samples, single or in clips.

The cameras and the prior are read as ``OpenLaneDataset`` reads them and the annotation as
``LaneSegmentDataset`` reads it (the split's lane-segment collection, else the ``-ls.json`` files);
the targets are ``hgeo.data.vectors.vector_targets`` (the elements ``hgeo.metrics.vectormap`` scores).
A sample is a list of ``clip`` frames: with ``clip = 1`` the frame itself, with ``clip > 1`` (the
streaming model's training) the ``clip`` consecutive frames of its segment that end at it (those that
start the segment, for its first frames), oldest first. A frame holds ``OpenLaneDataset``'s camera
and prior fields (``images``, ``intrinsics``, ``ego_SE3_cam``, ``prior_cams``, ``prior_bev``, ``token``,
``image_hw``), ``ego_pose (4, 4)`` float64 (ego -> global, from the frame JSON's ``pose``) and
``vectors (n, P, 3)``, ``vector_labels (n,)``, ``vector_closed (n,)``; at most ``data.max_lanes``
elements. ``hgeo.data.vector_batch.collate_vectors`` batches the samples.
"""

from __future__ import annotations

import numpy as np
import torch

from hgeo.data.dataset import OpenLaneDataset
from hgeo.data.segment_dataset import CENTERLINE_KEYS, LaneSegmentDataset
from hgeo.data.vectors import ego_pose, vector_targets
from hgeo.dataformat import DatasetError


class VectorMapDataset(LaneSegmentDataset):
    """Vector-map frames of one split.

    Args:
        root, split, cfg, subset, with_images: as ``OpenLaneDataset``.
        num_points: points per map element (``model.num_points``).
        clip: frames per sample (``model.vectormap.frames_per_sample``).

    Raises:
        DatasetError: as ``LaneSegmentDataset``; a segment with fewer than ``clip`` frames, or a frame
            without a pose, naming the file.
    """

    def __init__(self, root, split: str, cfg=None, subset: str | None = None, with_images: bool = True,
                 num_points: int = 20, clip: int = 1):
        super().__init__(root, split, cfg, subset, with_images)
        if clip < 1 or num_points < 2:
            raise ValueError(f"VectorMapDataset: clip >= 1 and num_points >= 2 required, got {clip}, {num_points}")
        self.num_points, self.clip = num_points, clip
        self._first: list[int] = []  # index of the first frame of each frame's segment
        self._count: dict[str, int] = {}
        for i, (_, seg, _) in enumerate(self.tokens):
            self._first.append(i if i == 0 or self.tokens[i - 1][1] != seg else self._first[i - 1])
            self._count[seg] = self._count.get(seg, 0) + 1
        short = sorted(s for s, n in self._count.items() if n < clip)
        if short:
            raise DatasetError(f"{self.root / split / short[0]}: {self._count[short[0]]} frames, but "
                               f"vectormap.clip_frames = {clip} consecutive frames are needed per sample")

    def clip_indices(self, idx: int) -> list[int]:
        """The frames of sample ``idx``, oldest first (module docstring)."""
        first = self._first[idx]
        start = max(first, idx - self.clip + 1)
        return list(range(start, start + self.clip))

    def frame(self, idx: int) -> dict:
        """One frame: camera and prior fields, ``ego_pose`` and the vector targets."""
        sample = {k: v for k, v in OpenLaneDataset.__getitem__(self, idx).items() if k not in CENTERLINE_KEYS}
        ann, source = self.annotation(idx)
        try:
            targets = vector_targets(ann, self.num_points, self.cfg.max_lanes)
            pose = ego_pose(self.info(idx), str(self.info_path(idx)))
        except (KeyError, TypeError, ValueError) as e:
            raise DatasetError(f"{source}: frame {'/'.join(self.tokens[idx])}: {e}") from None
        sample["ego_pose"] = torch.from_numpy(pose)
        return sample | {k: torch.from_numpy(np.ascontiguousarray(v)) for k, v in targets.items()}

    def __getitem__(self, idx: int) -> list[dict]:
        return [self.frame(i) for i in self.clip_indices(idx)]


__all__ = ["VectorMapDataset"]

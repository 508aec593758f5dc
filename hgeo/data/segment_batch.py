"""``SegmentBatch``: the padded tensors of the lane-segment benchmark, and ``collate_segments``.

The camera and prior fields are ``Batch``'s; the annotation is the ``-ls.json`` one (B batch, N the
most lane segments of a sample in the batch, at least 1; padding zeros, ``segment_valid`` marks the
real rows). Pedestrian crossings are lane segments of category 1 (``hgeo.data.segments``).
"""

from __future__ import annotations

from dataclasses import dataclass, fields, replace
from typing import Any

import torch

from hgeo.data.batch import collate


@dataclass(frozen=True)
class SegmentBatch:
    """A collated lane-segment batch.

    Attributes:
        images, intrinsics, ego_SE3_cam, prior_bev, prior_cams, tokens, image_hw: as ``Batch``.
        segments: (B, N, 3, 10, 3) float32 metres (ego): centerline, left and right boundary.
        segment_valid: (B, N) bool.
        segment_labels: (B, N) int64: 0 lane segment, 1 pedestrian crossing.
        left_types, right_types: (B, N) int64 laneline types 0 none, 1 solid, 2 dashed.
        topology_lsls: (B, N, N) float32 0/1 (pedestrian crossings have no edges).
    """

    images: torch.Tensor
    intrinsics: torch.Tensor
    ego_SE3_cam: torch.Tensor
    prior_bev: torch.Tensor
    segments: torch.Tensor
    segment_valid: torch.Tensor
    segment_labels: torch.Tensor
    left_types: torch.Tensor
    right_types: torch.Tensor
    topology_lsls: torch.Tensor
    tokens: list[tuple[str, str, str]]
    image_hw: list[tuple[int, int]]
    prior_cams: torch.Tensor | None = None

    def to(self, device: torch.device | str, non_blocking: bool = False) -> SegmentBatch:
        """A copy with every tensor on ``device``."""
        return replace(self, **{f.name: getattr(self, f.name).to(device, non_blocking=non_blocking)
                                for f in fields(self) if isinstance(getattr(self, f.name), torch.Tensor)})

    def pin_memory(self) -> SegmentBatch:
        return replace(self, **{f.name: getattr(self, f.name).pin_memory()
                                for f in fields(self) if isinstance(getattr(self, f.name), torch.Tensor)})

    def __len__(self) -> int:
        return self.images.shape[0]


SEGMENT_KEYS = ("segments", "segment_labels", "left_types", "right_types", "topology_lsls")


def collate_segments(samples: list[dict[str, Any]]) -> SegmentBatch:
    """Collate ``LaneSegmentDataset`` samples into a ``SegmentBatch``.

    Each sample holds ``Batch``'s camera and prior fields and ``segments (n, 3, 10, 3)``,
    ``segment_labels``, ``left_types``, ``right_types`` (n,), ``topology_lsls (n, n)``.

    Raises:
        ValueError: an empty list or inconsistent per-sample shapes (naming the sample).
    """
    if not samples:
        raise ValueError("collate_segments: empty list of samples")
    for s in samples:
        n = s["segments"].shape[0]
        shapes = [tuple(s[k].shape) for k in SEGMENT_KEYS]
        if shapes != [(n, 3, 10, 3), (n,), (n,), (n,), (n, n)]:
            raise ValueError(f"collate_segments: sample {s.get('token')} has {dict(zip(SEGMENT_KEYS, shapes))}")
    cams = collate([camera_part(s) for s in samples])
    N = max(1, max(s["segments"].shape[0] for s in samples))
    B = len(samples)
    segments = torch.zeros(B, N, 3, 10, 3)
    valid = torch.zeros(B, N, dtype=torch.bool)
    ints = {k: torch.zeros(B, N, dtype=torch.int64) for k in ("segment_labels", "left_types", "right_types")}
    topo = torch.zeros(B, N, N)
    for b, s in enumerate(samples):
        n = s["segments"].shape[0]
        segments[b, :n] = torch.as_tensor(s["segments"], dtype=torch.float32)
        valid[b, :n] = True
        for k, column in ints.items():
            column[b, :n] = torch.as_tensor(s[k], dtype=torch.int64)
        topo[b, :n, :n] = torch.as_tensor(s["topology_lsls"], dtype=torch.float32)
    return SegmentBatch(images=cams.images, intrinsics=cams.intrinsics, ego_SE3_cam=cams.ego_SE3_cam,
                        prior_bev=cams.prior_bev, prior_cams=cams.prior_cams, segments=segments, segment_valid=valid,
                        **ints, topology_lsls=topo, tokens=cams.tokens, image_hw=cams.image_hw)


def camera_part(s: dict, keys: tuple[str, ...] = SEGMENT_KEYS) -> dict:
    """The sample's camera and prior fields (every field but ``keys``) with an empty centerline
    annotation (for ``collate``)."""
    out = {k: v for k, v in s.items() if k not in keys}
    out |= {"lanes": torch.zeros(0, 11, 3), "te_boxes": torch.zeros(0, 4), "te_labels": torch.zeros(0, dtype=torch.int64),
            "topology_ll": torch.zeros(0, 0), "topology_lt": torch.zeros(0, 0)}
    return out




__all__ = ["SegmentBatch", "camera_part", "collate_segments"]

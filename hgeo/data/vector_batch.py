"""``VectorBatch``: the padded tensors of the vector-map benchmark, and ``collate_vectors``.

A batch of B samples of T frames each (``clip = T``; ``hgeo.data.vector_dataset``) holds B * T
frames, sample-major: frame ``b * T + t`` is frame t of sample b, oldest first. The camera and prior
fields are ``Batch``'s over those frames; N is the most map elements of a frame in the batch (at least
1), padding zeros, ``vector_valid`` marks the real rows.
"""

from __future__ import annotations

from dataclasses import dataclass, fields, replace
from typing import Any

import torch

from hgeo.data.batch import collate
from hgeo.data.segment_batch import camera_part

VECTOR_KEYS = ("vectors", "vector_labels", "vector_closed")


@dataclass(frozen=True)
class VectorBatch:
    """A collated vector-map batch (module docstring for the frame order).

    Attributes:
        images, intrinsics, ego_SE3_cam, prior_bev, prior_cams, tokens, image_hw: as ``Batch``, over the
            B * T frames.
        ego_pose: (B * T, 4, 4) float64 ego -> global.
        vectors: (B * T, N, P, 3) float32 metres (ego).
        vector_valid: (B * T, N) bool.
        vector_labels: (B * T, N) int64 indices into ``hgeo.data.vectors.VECTOR_CLASSES``.
        vector_closed: (B * T, N) bool: a closed ring (point order and start point free).
        clip: T, frames per sample.
    """

    images: torch.Tensor
    intrinsics: torch.Tensor
    ego_SE3_cam: torch.Tensor
    prior_bev: torch.Tensor
    ego_pose: torch.Tensor
    vectors: torch.Tensor
    vector_valid: torch.Tensor
    vector_labels: torch.Tensor
    vector_closed: torch.Tensor
    tokens: list[tuple[str, str, str]]
    image_hw: list[tuple[int, int]]
    clip: int = 1
    prior_cams: torch.Tensor | None = None

    def to(self, device: torch.device | str, non_blocking: bool = False) -> VectorBatch:
        """A copy with every tensor on ``device``."""
        return replace(self, **{f.name: getattr(self, f.name).to(device, non_blocking=non_blocking)
                                for f in fields(self) if isinstance(getattr(self, f.name), torch.Tensor)})

    def pin_memory(self) -> VectorBatch:
        return replace(self, **{f.name: getattr(self, f.name).pin_memory()
                                for f in fields(self) if isinstance(getattr(self, f.name), torch.Tensor)})

    def __len__(self) -> int:
        return self.images.shape[0]


def collate_vectors(samples: list[list[dict[str, Any]]]) -> VectorBatch:
    """Collate ``VectorMapDataset`` samples (lists of T frames each) into a ``VectorBatch``.

    Raises:
        ValueError: an empty list, samples of different lengths or inconsistent per-frame shapes
            (naming the frame).
    """
    if not samples or not all(isinstance(s, (list, tuple)) and s for s in samples):
        raise ValueError("collate_vectors: expected a non-empty list of non-empty frame lists")
    T = len(samples[0])
    if any(len(s) != T for s in samples):
        raise ValueError(f"collate_vectors: samples of {sorted({len(s) for s in samples})} frames; one clip length needed")
    frames = [f for s in samples for f in s]
    P = frames[0]["vectors"].shape[1]
    for f in frames:
        n = f["vectors"].shape[0]
        shapes = [tuple(f[k].shape) for k in VECTOR_KEYS]
        if shapes != [(n, P, 3), (n,), (n,)] or tuple(f["ego_pose"].shape) != (4, 4):
            raise ValueError(f"collate_vectors: frame {f.get('token')} has {dict(zip(VECTOR_KEYS, shapes))}, "
                             f"ego_pose {tuple(f['ego_pose'].shape)}")
    cams = collate([camera_part(f, VECTOR_KEYS + ("ego_pose",)) for f in frames])
    N = max(1, max(f["vectors"].shape[0] for f in frames))
    M = len(frames)
    vectors = torch.zeros(M, N, P, 3)
    valid = torch.zeros(M, N, dtype=torch.bool)
    labels = torch.zeros(M, N, dtype=torch.int64)
    closed = torch.zeros(M, N, dtype=torch.bool)
    for i, f in enumerate(frames):
        n = f["vectors"].shape[0]
        vectors[i, :n] = torch.as_tensor(f["vectors"], dtype=torch.float32)
        valid[i, :n] = True
        labels[i, :n] = torch.as_tensor(f["vector_labels"], dtype=torch.int64)
        closed[i, :n] = torch.as_tensor(f["vector_closed"], dtype=torch.bool)
    return VectorBatch(images=cams.images, intrinsics=cams.intrinsics, ego_SE3_cam=cams.ego_SE3_cam,
                       prior_bev=cams.prior_bev, prior_cams=cams.prior_cams,
                       ego_pose=torch.stack([torch.as_tensor(f["ego_pose"], dtype=torch.float64) for f in frames]),
                       vectors=vectors, vector_valid=valid, vector_labels=labels, vector_closed=closed,
                       tokens=cams.tokens, image_hw=cams.image_hw, clip=T)


__all__ = ["VectorBatch", "collate_vectors"]

"""Polyline denoising queries (DN-DETR, DINO; for maps SQD-MapNet, TopoStreamer), training only.

``noised_lanes`` turns the GT centerlines of a batch into ``groups`` noised copies: each copy of a
lane is shifted (uniform in ``[-shift, shift]`` metres in x and y), scaled about its centre
(``1 +- scale``) and jittered per point (Gaussian, ``jitter`` metres); a fraction ``flip`` of the
copies is labelled "no lane" (their class target is background and they carry no point loss). The
decoder reconstructs the GT from them through extra queries whose self-attention is kept apart from
the matched queries and from the other groups; their targets are known, so no matching is needed.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch

from .config import DenoiseConfig, ModelConfig
from .coords import to_normalized


@dataclass(frozen=True)
class DenoisingQueries:
    """Noised GT lanes for one batch, ``groups`` copies of the N padded GT slots each.

    Attributes:
        refs: normalised noised points, the queries' first references, (B, G * N, K, 3).
        positive: the copy reconstructs its lane (False: flipped to "no lane", or padding), (B, G * N).
        valid: the slot holds a real GT lane (padding False), (B, G * N).
        gt_index: the GT slot each query reconstructs, (G * N,).
    """

    refs: torch.Tensor
    positive: torch.Tensor
    valid: torch.Tensor
    gt_index: torch.Tensor


def noised_lanes(lanes: torch.Tensor, valid: torch.Tensor, dn: DenoiseConfig, cfg: ModelConfig,
                 generator: torch.Generator | None = None) -> DenoisingQueries:
    """The denoising queries of a batch.

    Args:
        lanes: GT centerlines, ego metres.
        valid: which GT slots are real.
        dn: the noise (``DenoiseConfig``).
        cfg: the model config (BEV range for the normalisation).
        generator: random source (the training loop's, for reproducible runs).

    Returns:
        ``DenoisingQueries`` with G = ``dn.groups``.

    Shape:
        - lanes: :math:`(B, N, K, 3)`; valid: :math:`(B, N)` bool.
    """
    if lanes.dim() != 4 or valid.shape != lanes.shape[:2]:
        raise ValueError(f"lanes must be (B, N, K, 3) and valid (B, N), got {tuple(lanes.shape)}, {tuple(valid.shape)}")
    B, N, K, _ = lanes.shape
    G = dn.groups
    dev = lanes.device

    def rand(*shape):
        return torch.rand(*shape, generator=generator).to(dev)

    x = lanes[:, None].expand(B, G, N, K, 3).float()
    centre = x.mean(3, keepdim=True)
    scale = 1 + (2 * rand(B, G, N, 1, 1) - 1) * dn.scale
    shift = (2 * rand(B, G, N, 1, 2) - 1) * dn.shift
    jitter = torch.randn(B, G, N, K, 2, generator=generator).to(dev) * dn.jitter
    xy = (x[..., :2] - centre[..., :2]) * scale + centre[..., :2] + shift + jitter
    noised = torch.cat([xy, x[..., 2:]], -1)
    refs = to_normalized(noised, cfg).clamp(1e-3, 1 - 1e-3).reshape(B, G * N, K, 3)
    v = valid[:, None].expand(B, G, N).reshape(B, G * N)
    positive = v & (rand(B, G * N) >= dn.flip)
    gt_index = torch.arange(N, device=dev).repeat(G)
    return DenoisingQueries(refs, positive, v, gt_index)


__all__ = ["DenoisingQueries", "noised_lanes"]

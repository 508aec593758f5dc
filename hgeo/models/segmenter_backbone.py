"""A trained perspective segmenter as the topology model's image backbone.

The segmenter (``hgeo.segmenter``, a UNet trained on the rendered semantic labels) already knows where
dividers, road boundaries, crossings and stop lines are in each camera image. ``SegmenterBackbone``
takes its decoder features at stride 4 and its class probabilities (average-pooled to the same
stride), concatenates them and maps them to ``out_dim`` with a trainable 1x1 convolution. The
BEV encoder then samples these maps as it samples the small ResNet's.

With ``frozen`` the UNet's weights stay fixed and its BatchNorm stays in eval mode. With ``cache`` as
well, each camera image's frozen features are kept in memory, keyed by the frame token, the camera
index and a fingerprint of the image (its sum and a strided sample): a frame seen again (every epoch
after the first) runs only the projection, the BEV encoder and the decoder. A view zeroed by
``train.drop_views`` has another fingerprint, so it is computed, not read from its clean entry.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn

FEATURE_LEVEL = 2  # stride 4


class SegmenterBackbone(nn.Module):
    """images (N, 3, H, W), ImageNet-normalised -> features (N, out_dim, ceil(H'/4), ceil(W'/4)).

    Args:
        unet: a ``hgeo.segmenter.model.UNet`` (at least 3 levels), usually loaded from a checkpoint.
        out_dim: feature channels the BEV encoder expects (``embed_dim``).
        frozen: no gradient into the UNet; BatchNorm in eval mode.
        cache: with ``frozen``, memoise each image's frozen features (see the module docstring).
        store: the dict that holds them (default: a new one). ``build_model`` passes one per segmenter
            checkpoint file, so a model rebuilt in the same process (a resumed chunk of training, an
            evaluation) finds the features already computed.

    Shape:
        - images: :math:`(N, 3, H, W)`; keys: N hashable items or None (no caching).
        - Output: :math:`(N, out_dim, h, w)`, ``h = ceil(H' / 4)`` with H' padded to a multiple of
          ``2 ** (levels - 1)``.
    """

    def __init__(self, unet: nn.Module, out_dim: int, frozen: bool, cache: bool = True,
                 store: dict | None = None) -> None:
        super().__init__()
        if len(unet.down) <= FEATURE_LEVEL:
            raise ValueError(f"the segmenter needs >= {FEATURE_LEVEL + 1} levels, got {len(unet.down)}")
        self.unet = unet
        self.frozen = bool(frozen)
        self.use_cache = self.frozen and bool(cache)
        self._cache: dict = {} if store is None else store
        if self.frozen:
            for p in self.unet.parameters():
                p.requires_grad_(False)
        in_ch = unet.down[FEATURE_LEVEL][0].out_channels + unet.head.out_channels
        self.proj = nn.Sequential(nn.Conv2d(in_ch, out_dim, 1), nn.GroupNorm(min(8, out_dim), out_dim),
                                  nn.ReLU(inplace=True), nn.Conv2d(out_dim, out_dim, 3, 1, 1))

    def train(self, mode: bool = True) -> SegmenterBackbone:
        super().train(mode)
        if self.frozen:
            self.unet.eval()
        return self

    def segmenter_features(self, images: torch.Tensor) -> torch.Tensor:
        """(N, 3, H, W) normalised images -> (N, C_feat + K, h, w) stride-4 features and probabilities."""
        logits, feat = self.unet.features(images, level=FEATURE_LEVEL, normalised=True)
        probs = logits.softmax(1)
        probs = F.pad(probs, (0, feat.shape[-1] * 4 - probs.shape[-1], 0, feat.shape[-2] * 4 - probs.shape[-2]))
        return torch.cat([feat, F.avg_pool2d(probs, 4)], dim=1)

    def _frozen_features(self, images: torch.Tensor, keys: list | None) -> torch.Tensor:
        with torch.no_grad():
            if not self.use_cache or keys is None:
                return self.segmenter_features(images)
            flat = images.flatten(1)
            fps = torch.stack([flat.sum(1), flat[:, ::97].sum(1)], 1).tolist()
            full = [(k, round(a, 3), round(b, 3)) for k, (a, b) in zip(keys, fps, strict=True)]
            missing = [i for i, k in enumerate(full) if k not in self._cache]
            if missing:
                new = self.segmenter_features(images[missing])
                for i, f in zip(missing, new, strict=True):
                    self._cache[full[i]] = f.to(torch.float16)
            return torch.stack([self._cache[k] for k in full]).to(images.dtype)

    def forward(self, images: torch.Tensor, keys: list | None = None) -> torch.Tensor:
        if images.dim() != 4 or images.shape[1] != 3:
            raise ValueError(f"images must have shape (N, 3, H, W), got {tuple(images.shape)}")
        if keys is not None and len(keys) != images.shape[0]:
            raise ValueError(f"{len(keys)} keys for {images.shape[0]} images")
        feats = self._frozen_features(images, keys) if self.frozen else self.segmenter_features(images)
        return self.proj(feats)

    def cache_size(self) -> int:
        """Images whose frozen features are held in memory."""
        return len(self._cache)


__all__ = ["SegmenterBackbone"]

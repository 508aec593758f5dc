"""A small UNet for perspective road-structure segmentation, in plain PyTorch.

Encoder: ``len(channels)`` levels of ``blocks`` 3x3 conv-BN-ReLU layers, a 2x2 max-pool between
levels. Decoder: bilinear 2x upsampling, concatenation with the encoder's skip at that level,
``blocks`` conv layers; a 1x1 conv gives the class logits at the input resolution (thin lane
markings are a few pixels wide, so the full-resolution skip matters). Inputs of any size are
zero-padded to a multiple of ``2 ** (levels - 1)`` and the logits cropped back.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn

from hgeo.segmenter.config import SEG_CLASSES, SegModelConfig

IMAGE_MEAN = (0.485, 0.456, 0.406)
IMAGE_STD = (0.229, 0.224, 0.225)


def _convs(cin: int, cout: int, blocks: int) -> nn.Sequential:
    layers = []
    for b in range(blocks):
        layers += [nn.Conv2d(cin if b == 0 else cout, cout, 3, padding=1, bias=False), nn.BatchNorm2d(cout),
                   nn.ReLU(inplace=True)]
    return nn.Sequential(*layers)


class UNet(nn.Module):
    """Images in [0, 1] -> per-pixel logits over ``SEG_CLASSES``.

    Args:
        cfg: channels and depth (``SegModelConfig``).
        num_classes: output channels (default ``len(SEG_CLASSES)``).

    Shape:
        - Input: :math:`(B, 3, h, w)` float, RGB in [0, 1] (normalised inside).
        - Output: :math:`(B, K, h, w)` logits, ``K = num_classes``.
    """

    def __init__(self, cfg: SegModelConfig | None = None, num_classes: int = len(SEG_CLASSES)):
        super().__init__()
        cfg = cfg or SegModelConfig()
        ch = list(cfg.channels)
        self.down = nn.ModuleList([_convs(3 if i == 0 else ch[i - 1], c, cfg.blocks) for i, c in enumerate(ch)])
        self.up = nn.ModuleList([_convs(ch[i + 1] + ch[i], ch[i], cfg.blocks) for i in range(len(ch) - 1)])
        self.head = nn.Conv2d(ch[0], num_classes, 1)
        self.register_buffer("mean", torch.tensor(IMAGE_MEAN).view(1, 3, 1, 1), persistent=False)
        self.register_buffer("std", torch.tensor(IMAGE_STD).view(1, 3, 1, 1), persistent=False)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.features(x, level=len(self.down) - 1)[0]

    def features(self, x: torch.Tensor, level: int = 2, normalised: bool = False) -> tuple[torch.Tensor, torch.Tensor]:
        """Logits and the decoder's feature map at stride ``2 ** level``.

        Args:
            x: images, RGB in [0, 1]; or already ImageNet-normalised when ``normalised``.
            level: 0 .. levels - 1; the map after the decoder stage at that level (the deepest
                encoder level when ``level = levels - 1``).

        Shape:
            - x: :math:`(B, 3, h, w)`.
            - Returns: logits :math:`(B, K, h, w)` and features :math:`(B, channels[level],
              ceil(h' / 2^level), ceil(w' / 2^level))`, h' and w' padded to a multiple of ``2 ** (levels - 1)``.
        """
        if x.dim() != 4 or x.shape[1] != 3:
            raise ValueError(f"images must have shape (B, 3, h, w), got {tuple(x.shape)}")
        if not 0 <= level < len(self.down):
            raise ValueError(f"level must be in 0..{len(self.down) - 1}, got {level}")
        h, w = x.shape[-2:]
        m = 2 ** (len(self.down) - 1)
        if not normalised:
            x = (x - self.mean) / self.std
        x = F.pad(x, (0, (-w) % m, 0, (-h) % m))
        skips = []
        for i, block in enumerate(self.down):
            x = block(x if i == 0 else F.max_pool2d(x, 2))
            skips.append(x)
        feat = x
        for i in reversed(range(len(self.up))):
            x = F.interpolate(x, size=skips[i].shape[-2:], mode="bilinear", align_corners=False)
            x = self.up[i](torch.cat([x, skips[i]], dim=1))
            if i == level:
                feat = x
        return self.head(x)[..., :h, :w], feat


__all__ = ["IMAGE_MEAN", "IMAGE_STD", "UNet"]

"""BEVFormer-style BEV encoder: spatial cross-attention with ``grid_sample``.

Each BEV cell is a pillar with reference points at ``pillar_heights`` (metres). They are projected
into every camera with ``cam_SE3_ego = inv(ego_SE3_cam)`` and K (OpenCV axes, pixels of the
resized image), normalised by the image size, and image features are sampled at the reference
points plus learned offsets with learned weights per head (the pure-PyTorch deformable-attention
fallback, one feature level). Cameras a pillar does not hit contribute nothing; the sum over hit
cameras is divided by their count (as BEVFormer). The temporal self-attention of BEVFormer is
replaced by a 3x3 depthwise convolution over the BEV grid (no history here).

``PriorEmbedding`` is the other BEV input (``ModelConfig.bev_input``): the road-structure prior
raster embedded on the same grid.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn

from .config import ModelConfig
from .coords import bev_cell_uv, to_meters
from .positional import grid_sine_2d


def project_pillars(
    pillars: torch.Tensor, intrinsics: torch.Tensor, ego_SE3_cam: torch.Tensor, image_hw: tuple[int, int]
) -> tuple[torch.Tensor, torch.Tensor]:
    """pillars (Nq, Z, 3) ego metres, intrinsics (B, C, 3, 3), ego_SE3_cam (B, C, 4, 4).

    Returns uv (B, C, Nq, Z, 2) in [0, 1] image coordinates (x / W, y / H) and valid (B, C, Nq, Z)
    (in front of the camera, depth > 0.1 m, inside the image).
    """
    cam_SE3_ego = torch.linalg.inv(ego_SE3_cam)
    R, t = cam_SE3_ego[..., :3, :3], cam_SE3_ego[..., :3, 3]
    p = torch.einsum("bcij,nzj->bcnzi", R, pillars) + t[:, :, None, None, :]
    pix = torch.einsum("bcij,bcnzj->bcnzi", intrinsics, p)
    depth = pix[..., 2]
    uv = pix[..., :2] / depth.clamp(min=1e-5)[..., None]
    H, W = image_hw
    uv = uv / torch.tensor([W, H], dtype=uv.dtype, device=uv.device)
    valid = (depth > 0.1) & (uv[..., 0] >= 0) & (uv[..., 0] <= 1) & (uv[..., 1] >= 0) & (uv[..., 1] <= 1)
    return uv, valid


class SpatialCrossAttention(nn.Module):
    def __init__(self, dim: int, heads: int, n_z: int, n_points: int) -> None:
        super().__init__()
        self.dim, self.heads, self.n_z, self.n_points = dim, heads, n_z, n_points
        self.offsets = nn.Linear(dim, heads * n_z * n_points * 2)
        self.weights = nn.Linear(dim, heads * n_z * n_points)
        self.value_proj = nn.Linear(dim, dim)
        self.out_proj = nn.Linear(dim, dim)
        nn.init.zeros_(self.offsets.weight)
        nn.init.uniform_(self.offsets.bias, -0.02, 0.02)
        nn.init.zeros_(self.weights.weight)
        nn.init.zeros_(self.weights.bias)

    def forward(self, query: torch.Tensor, feats: torch.Tensor, uv: torch.Tensor, valid: torch.Tensor) -> torch.Tensor:
        """query (B, Nq, D); feats (B, C, D, h, w); uv (B, C, Nq, Z, 2); valid (B, C, Nq, Z) -> (B, Nq, D)."""
        B, Nq, D = query.shape
        C, h, w = feats.shape[1], feats.shape[-2], feats.shape[-1]
        Hh, Z, P = self.heads, self.n_z, self.n_points
        dh = D // Hh
        value = self.value_proj(feats.permute(0, 1, 3, 4, 2)).reshape(B * C, h, w, Hh, dh)
        value = value.permute(0, 3, 4, 1, 2).reshape(B * C * Hh, dh, h, w)
        off = self.offsets(query).view(B, Nq, Hh, Z, P, 2)
        off = off / torch.tensor([w, h], dtype=off.dtype, device=off.device)  # offsets in feature cells
        loc = uv[:, :, :, None, :, None, :] + off[:, None]  # (B, C, Nq, Hh, Z, P, 2)
        grid = (2 * loc - 1).permute(0, 1, 3, 2, 4, 5, 6).reshape(B * C * Hh, Nq, Z * P, 2)
        sampled = F.grid_sample(value, grid, mode="bilinear", padding_mode="zeros", align_corners=False)
        sampled = sampled.view(B, C, Hh, dh, Nq, Z, P)
        attn = self.weights(query).view(B, Nq, Hh, Z * P).softmax(-1).view(B, Nq, Hh, Z, P)
        attn = attn.permute(0, 2, 1, 3, 4)[:, None]  # (B, 1, Hh, Nq, Z, P)
        vmask = valid.to(query.dtype)[:, :, None, :, :, None]  # (B, C, 1, Nq, Z, 1)
        wgt = (attn * vmask).flatten(-2)  # (B, C, Hh, Nq, Z * P): invalid projections weigh 0
        out = torch.einsum("bchdnk,bchnk->bchdn", sampled.flatten(-2), wgt)  # (B, C, Hh, dh, Nq)
        hits = valid.any(-1).to(query.dtype)  # (B, C, Nq)
        out = out.sum(1) / hits.sum(1).clamp(min=1.0)[:, None, None, :]
        return self.out_proj(out.reshape(B, D, Nq).transpose(1, 2))


class BEVEncoderLayer(nn.Module):
    def __init__(self, cfg: ModelConfig) -> None:
        super().__init__()
        D = cfg.embed_dim
        self.bev_hw = (cfg.bev_h, cfg.bev_w)
        self.sca = SpatialCrossAttention(D, cfg.num_heads, len(cfg.pillar_heights), cfg.sca_points)
        self.mix = nn.Conv2d(D, D, 3, 1, 1, groups=D)
        self.ffn = nn.Sequential(nn.Linear(D, cfg.ffn_dim), nn.ReLU(inplace=True), nn.Linear(cfg.ffn_dim, D))
        self.n1, self.n2, self.n3 = nn.LayerNorm(D), nn.LayerNorm(D), nn.LayerNorm(D)

    def forward(self, q, pos, feats, uv, valid):
        B, _, D = q.shape
        h, w = self.bev_hw
        grid = q.transpose(1, 2).reshape(B, D, h, w)
        q = self.n1(q + self.mix(grid).flatten(2).transpose(1, 2))
        q = self.n2(q + self.sca(q + pos, feats, uv, valid))
        return self.n3(q + self.ffn(q))


class BEVEncoder(nn.Module):
    """Image features (B, C, D, h, w) + calibration -> BEV features (B, bev_h * bev_w, D), row-major
    over the BEV grid (row 0 front, column 0 left, as docs/hgeo_design.md)."""

    def __init__(self, cfg: ModelConfig) -> None:
        super().__init__()
        self.cfg = cfg
        D, N = cfg.embed_dim, cfg.bev_h * cfg.bev_w
        self.bev_query = nn.Parameter(torch.randn(N, D) * 0.02)
        self.cam_embed = nn.Parameter(torch.zeros(cfg.views, D))
        self.layers = nn.ModuleList(BEVEncoderLayer(cfg) for _ in range(cfg.bev_layers))
        uv = bev_cell_uv(cfg.bev_h, cfg.bev_w).reshape(N, 2)
        xy = to_meters(uv, cfg)
        z = torch.tensor(cfg.pillar_heights, dtype=torch.float32)
        pillars = torch.cat([xy[:, None, :].expand(N, len(z), 2), z[None, :, None].expand(N, len(z), 1)], -1)
        self.register_buffer("pillars", pillars, persistent=False)
        self.register_buffer("pos", grid_sine_2d(cfg.bev_h, cfg.bev_w, D), persistent=False)

    def forward(self, feats, intrinsics, ego_SE3_cam, image_hw):
        B = feats.shape[0]
        if feats.shape[1] > self.cam_embed.shape[0]:
            raise ValueError(f"feats {tuple(feats.shape)} holds {feats.shape[1]} camera views, the model takes "
                             f"{self.cam_embed.shape[0]} (model.num_cams)")
        feats = feats + self.cam_embed[None, : feats.shape[1], :, None, None]
        uv, valid = project_pillars(self.pillars, intrinsics, ego_SE3_cam, image_hw)
        q = self.bev_query[None].expand(B, -1, -1)
        pos = self.pos[None]
        for layer in self.layers:
            q = layer(q, pos, feats, uv, valid)
        return q


class PriorEmbedding(nn.Module):
    """prior_bev (B, C, Hp, Wp) -> BEV features (B, bev_h * bev_w, D), row-major like ``BEVEncoder``.

    The prior is resampled (area) to 4 x the BEV grid, so each BEV cell sees a 4 x 4 patch of it
    (its sub-cell layout), and embedded by a stride-4 4x4 convolution, ReLU and a 3x3 convolution.
    The grids share the BEV range (``data.bev_range``): row 0 front, column 0 left in both.
    """

    RATIO = 4

    def __init__(self, cfg: ModelConfig) -> None:
        super().__init__()
        self.hw = (cfg.bev_h * self.RATIO, cfg.bev_w * self.RATIO)
        C, D = cfg.num_prior_channels, cfg.embed_dim
        self.net = nn.Sequential(nn.Conv2d(C, D, self.RATIO, self.RATIO), nn.ReLU(inplace=True),
                                 nn.Conv2d(D, D, 3, 1, 1))

    def forward(self, prior_bev: torch.Tensor) -> torch.Tensor:
        if prior_bev.dim() != 4 or prior_bev.shape[1] != self.net[0].in_channels:
            raise ValueError(f"prior_bev must be (B, {self.net[0].in_channels}, Hp, Wp), got {tuple(prior_bev.shape)}")
        x = prior_bev.clamp(0.0, 1.0)  # a sum over cameras: overlapping views count once
        if tuple(x.shape[-2:]) != self.hw:
            x = F.interpolate(x, size=self.hw, mode="area")
        return self.net(x).flatten(2).transpose(1, 2)


def camera_bev(backbone: nn.Module, encoder: BEVEncoder, prior_embed: PriorEmbedding | None, cfg: ModelConfig,
               batch, neck: nn.Module | None = None) -> torch.Tensor:
    """The BEV features a decoder reads (``ModelConfig.bev_input``): the camera images through
    ``backbone`` and ``encoder``, the embedded prior (``prior_embed``), or their sum, then through
    ``neck`` when given (``hgeo.models.bev_neck.BEVNeck``, ``ModelConfig.bev_neck``). Reads ``images``,
    ``intrinsics``, ``ego_SE3_cam``, ``prior_bev`` and ``tokens`` (the backbone's feature-cache keys) of
    ``batch`` (a dict or a batch dataclass).

    Shape:
        - images :math:`(B, C, 3, H, W)`; output :math:`(B, bev_h * bev_w, D)`, row-major.
    """
    def field(name):
        return batch.get(name) if isinstance(batch, dict) else getattr(batch, name, None)

    images = field("images")
    B, C, _, H, W = images.shape
    tokens = field("tokens")
    keys = None if tokens is None else [(tuple(t), c) for t in tokens for c in range(C)]
    feats = backbone(images.flatten(0, 1), keys)
    feats = feats.view(B, C, *feats.shape[1:])
    bev = None
    if cfg.bev_input != "prior":
        bev = encoder(feats, field("intrinsics"), field("ego_SE3_cam"), (H, W))
    if prior_embed is not None:
        emb = prior_embed(field("prior_bev"))
        bev = emb if bev is None else bev + emb
    return bev if neck is None else neck(bev)

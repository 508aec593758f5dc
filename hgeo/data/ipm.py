"""Inverse perspective mapping: per-camera perspective road maps -> one BEV evidence map.

The ground is the plane ``z = z0`` of the ego frame. For a ground point ``(x, y, z0)`` the camera
sees pixel ``p ~ K @ cam_SE3_ego[:3] @ (x, y, z0, 1)``; dropping the constant z column gives the
3x3 homography ``H = K @ [r1, r2, r3 * z0 + t]`` (``r_k`` columns of ``cam_SE3_ego``'s rotation,
``t`` its translation) from ``(x, y, 1)`` to homogeneous pixels. Every BEV cell centre is mapped
through ``H`` of each camera, the perspective maps are sampled there with
``torch.nn.functional.grid_sample`` (bilinear, zeros outside the image), cells behind a camera
(``depth <= 0.1 m``) get nothing, and the cameras are fused **additively** per class, as the
paper's Eq. 1 (``Map_bev = sum_n IPM(Map_n)``, not clamped: a marking two cameras see has evidence
up to 2; overlapping views reinforce rather than average, evidence seen by one camera only is
kept at full strength; ``fuse_cameras``). Cells beyond the IPM range
(``|x| > ipm_range[0]`` or ``|y| > ipm_range[1]``) are zeroed: far away the flat-ground
assumption and the pixel footprint make the projection unreliable.

**Raised classes** (``foot_channels``; by default ``road_boundary``: a kerb face stands 0.12 m
tall) are not on the ground plane: flat-ground IPM pushes a face of height ``h`` seen at ground
range ``R`` outward by ``R h / (H - h)`` (``H`` the camera height; 0.9 m for a 0.12 m kerb 11 m to
the side of a camera 1.55 m up). Their evidence is therefore kept only within ``cfg.ipm_foot_radius``
of the class's **foot**: the ground footprints of its foot pixels, the class pixels whose lower
neighbour is not the class (where the face meets the road). See ``foot_mask``.

BEV grid: ``bev_cell_centers`` is the one definition (``docs/hgeo_design.md``): row 0 is the
front (largest x), column 0 is the left (largest y).
"""

from __future__ import annotations

from dataclasses import replace

import torch
import torch.nn.functional as F

from hgeo.data.config import DataConfig

FOOT_SAMPLES = 6  # points per foot pixel, from its bottom edge to its top edge (foot_mask)
MIN_DEPTH = 0.1  # m: ground points closer to the image plane than this (or behind it) are not sampled


def bev_cell_centers(cfg: DataConfig | None = None, *, device=None, dtype=torch.float32) -> torch.Tensor:
    """Ego ``(x, y)`` of every BEV cell centre.

    Cell ``(i, j)``: ``x = X - (i + 0.5) * dx``, ``y = Y - (j + 0.5) * dy`` with ``(X, Y) = cfg.bev_range``
    and ``(dx, dy) = cfg.cell_size``.

    Args:
        cfg: the data config (``bev_size``, ``bev_range``); default ``DataConfig()``.

    Returns:
        Tensor of cell centres, metres.

    Shape:
        - Output: :math:`(H, W, 2)` with ``(H, W) = cfg.bev_size``, last axis ``(x, y)``.
    """
    cfg = cfg or DataConfig()
    H, W = cfg.bev_size
    dx, dy = cfg.cell_size
    x = cfg.bev_range[0] - (torch.arange(H, device=device, dtype=torch.float64) + 0.5) * dx
    y = cfg.bev_range[1] - (torch.arange(W, device=device, dtype=torch.float64) + 0.5) * dy
    xx, yy = torch.meshgrid(x, y, indexing="ij")
    return torch.stack([xx, yy], dim=-1).to(dtype)


def ipm_range_mask(cfg: DataConfig | None = None, *, device=None) -> torch.Tensor:
    """True for the BEV cells inside the IPM range.

    Shape:
        - Output: :math:`(H, W)` bool.
    """
    cfg = cfg or DataConfig()
    c = bev_cell_centers(cfg, device=device)
    return (c[..., 0].abs() <= cfg.ipm_range[0]) & (c[..., 1].abs() <= cfg.ipm_range[1])


def _check(name: str, t: torch.Tensor, shape: tuple) -> None:
    ok = t.dim() == len(shape) and all(s is None or a == s for a, s in zip(t.shape, shape))
    if not ok:
        want = "(" + ", ".join("*" if s is None else str(s) for s in shape) + ")"
        raise ValueError(f"{name} must have shape {want}, got {tuple(t.shape)}")


def ground_homography(intrinsics: torch.Tensor, ego_SE3_cam: torch.Tensor, z0: float = 0.0) -> torch.Tensor:
    """Homographies from ego ground-plane points ``(x, y, 1)`` at ``z = z0`` to homogeneous pixels.

    Args:
        intrinsics: camera matrices K, pixels.
        ego_SE3_cam: camera -> ego transforms (OpenCV camera axes: x right, y down, z forward).
        z0: ground height in the ego frame, metres.

    Returns:
        ``H`` with ``p ~ H @ (x, y, 1)``.

    Shape:
        - intrinsics: :math:`(*, 3, 3)`; ego_SE3_cam: :math:`(*, 4, 4)` (same leading dims).
        - Output: :math:`(*, 3, 3)`.

    Raises:
        ValueError: on shapes that do not match.
    """
    if intrinsics.shape[-2:] != (3, 3) or ego_SE3_cam.shape[-2:] != (4, 4) \
            or intrinsics.shape[:-2] != ego_SE3_cam.shape[:-2]:
        raise ValueError(f"intrinsics must be (*, 3, 3) and ego_SE3_cam (*, 4, 4) with the same leading dims, "
                         f"got {tuple(intrinsics.shape)} and {tuple(ego_SE3_cam.shape)}")
    cam_SE3_ego = torch.linalg.inv(ego_SE3_cam.to(torch.float64))
    R, t = cam_SE3_ego[..., :3, :3], cam_SE3_ego[..., :3, 3]
    M = torch.stack([R[..., :, 0], R[..., :, 1], R[..., :, 2] * z0 + t], dim=-1)
    return (intrinsics.to(torch.float64) @ M).to(intrinsics.dtype)


def project_bev_to_pixels(cfg: DataConfig, intrinsics: torch.Tensor,
                          ego_SE3_cam: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Pixel coordinates and camera depth of every BEV cell centre (on the ground plane ``z0``).

    Args:
        cfg: data config (grid, ``z0``).
        intrinsics: K per camera.
        ego_SE3_cam: camera -> ego per camera.

    Returns:
        ``(uv, depth)`` in float64: ``uv`` pixels (meaningless where ``depth <= MIN_DEPTH``),
        ``depth`` the point's z along the optical axis, metres.

    Shape:
        - intrinsics: :math:`(B, N, 3, 3)`, ego_SE3_cam: :math:`(B, N, 4, 4)`.
        - Output: uv :math:`(B, N, H, W, 2)`, depth :math:`(B, N, H, W)`.
    """
    _check("intrinsics", intrinsics, (None, None, 3, 3))
    _check("ego_SE3_cam", ego_SE3_cam, (intrinsics.shape[0], intrinsics.shape[1], 4, 4))
    Hm = ground_homography(intrinsics.to(torch.float64), ego_SE3_cam.to(torch.float64), cfg.z0)  # (B,N,3,3)
    c = bev_cell_centers(cfg, device=intrinsics.device, dtype=torch.float64)                      # (H,W,2)
    xy1 = torch.cat([c, torch.ones_like(c[..., :1])], dim=-1)                                     # (H,W,3)
    p = torch.einsum("bnij,hwj->bnhwi", Hm, xy1)
    depth = p[..., 2]
    return p[..., :2] / depth.clamp(min=MIN_DEPTH).unsqueeze(-1), depth


def project_bev_to_images(cfg: DataConfig, intrinsics: torch.Tensor, ego_SE3_cam: torch.Tensor,
                          image_hw: tuple[int, int]) -> tuple[torch.Tensor, torch.Tensor]:
    """Every BEV cell centre (on the ground plane) in every camera, as a ``grid_sample`` grid.

    Args:
        cfg: data config (grid, ``z0``).
        intrinsics: K per camera, for images of size ``image_hw``.
        ego_SE3_cam: camera -> ego per camera.
        image_hw: (h, w) of the perspective maps, pixels.

    Returns:
        ``(grid, visible)``: ``grid`` normalised to [-1, 1] for ``grid_sample`` (``align_corners=False``),
        ``visible`` True where the cell is in front of the camera (depth > ``MIN_DEPTH``).

    Shape:
        - intrinsics: :math:`(B, N, 3, 3)`, ego_SE3_cam: :math:`(B, N, 4, 4)`.
        - Output: grid :math:`(B, N, H, W, 2)`, visible :math:`(B, N, H, W)`.
    """
    uv, depth = project_bev_to_pixels(cfg, intrinsics, ego_SE3_cam)
    visible = depth > MIN_DEPTH
    h, w = image_hw
    grid = torch.stack([uv[..., 0] / w * 2 - 1, uv[..., 1] / h * 2 - 1], dim=-1)
    grid = torch.where(visible.unsqueeze(-1), grid, torch.full_like(grid, -2.0))  # off-image -> zeros
    return grid.to(intrinsics.dtype if intrinsics.is_floating_point() else torch.float32), visible


def camera_coverage(intrinsics: torch.Tensor, ego_SE3_cam: torch.Tensor, image_hw: tuple[int, int],
                    cfg: DataConfig | None = None) -> torch.Tensor:
    """True for the BEV cells whose ground-plane centre some camera images.

    Cells under and right beside the ego car are outside every view of a surround rig; IPM cannot
    put evidence there, so ``hgeo prior`` scores IoU only inside ``ipm_range_mask & camera_coverage``.

    Args:
        intrinsics: K per camera for images of size ``image_hw``.
        ego_SE3_cam: camera -> ego per camera.
        image_hw: (h, w) pixels.
        cfg: grid and ``z0``; default ``DataConfig()``.

    Shape:
        - intrinsics: :math:`(B, N, 3, 3)`, ego_SE3_cam: :math:`(B, N, 4, 4)`.
        - Output: :math:`(B, H, W)` bool.
    """
    cfg = cfg or DataConfig()
    grid, visible = project_bev_to_images(cfg, intrinsics, ego_SE3_cam, image_hw)
    inside = (grid.abs() <= 1.0).all(-1) & visible
    return inside.any(1)


def foot_channels(cfg: DataConfig, num_channels: int | None = None) -> tuple[int, ...]:
    """Channels of the prior (indices into ``cfg.prior.classes``) projected from their foot.

    ``num_channels``: the maps' C; when it is not ``len(cfg.prior.classes)`` the channels carry no
    names and none is treated as raised.
    """
    classes = cfg.prior.classes
    if num_channels is not None and num_channels != len(classes):
        return ()
    return tuple(k for k, c in enumerate(classes) if c in cfg.ipm_foot_classes)


def foot_mask(maps: torch.Tensor, intrinsics: torch.Tensor, ego_SE3_cam: torch.Tensor, cfg: DataConfig,
              bev_size: tuple[int, int]) -> torch.Tensor:
    """BEV points within ``cfg.ipm_foot_radius`` of the foot of a raised class, per camera and channel.

    A foot pixel is a pixel with evidence > 0.5 whose lower neighbour has evidence <= 0.5: the
    bottom of the class's run in its image column, where a vertical face meets the ground (the
    lowest visible part of a face is on the ground; the rest projects too far out). The ground
    footprint of each foot pixel (``FOOT_SAMPLES`` points from its bottom edge to its top edge, on
    the plane ``z0``) is binned into the BEV grid of ``bev_size`` cells (the supersampled grid in
    ``ipm``), and the bins are dilated by a disc of radius ``ipm_foot_radius``.

    Args:
        maps: per-camera evidence of the raised channels in [0, 1].
        intrinsics: K of images the size of ``maps``.
        ego_SE3_cam: camera -> ego.
        cfg: grid range, ``z0``, ``ipm_foot_radius``.
        bev_size: (H, W) of the grid the mask is on (covering ``cfg.bev_range``).

    Returns:
        Bool mask, True within the foot width of some foot point seen by that camera.

    Shape:
        - maps: :math:`(B, N, C, h, w)`; intrinsics: :math:`(B, N, 3, 3)`; ego_SE3_cam: :math:`(B, N, 4, 4)`.
        - Output: :math:`(B, N, C, H, W)`.
    """
    B, N, C = maps.shape[:3]
    Hf, Wf = bev_size
    dx, dy = 2 * cfg.bev_range[0] / Hf, 2 * cfg.bev_range[1] / Wf
    on = maps > 0.5
    below = torch.zeros_like(on)
    below[..., :-1, :] = on[..., 1:, :]
    b, n, k, i, j = torch.nonzero(on & ~below, as_tuple=True)                        # the foot pixels
    Hinv = torch.linalg.inv(ground_homography(intrinsics.to(torch.float64), ego_SE3_cam.to(torch.float64), cfg.z0))
    # FOOT_SAMPLES points from the pixel's bottom edge up to its top edge: the face meets the ground
    # somewhere in the pixel, so the whole ground footprint of the pixel is kept (it is centimetres
    # at 640 x 360 near the car, metres for a far pixel of a 128 x 72 image)
    t = torch.linspace(1.0, 0.0, FOOT_SAMPLES, dtype=torch.float64, device=maps.device)
    u = (j.to(torch.float64) + 0.5)[:, None].expand(-1, FOOT_SAMPLES)
    v = i.to(torch.float64)[:, None] + t[None]
    g = torch.einsum("fij,fsj->fsi", Hinv[b, n], torch.stack([u, v, torch.ones_like(u)], dim=-1))
    front = g[..., 2] > 1e-9                       # the ray meets the ground in front of the camera
    x = g[..., 0] / g[..., 2].clamp(min=1e-9)
    y = g[..., 1] / g[..., 2].clamp(min=1e-9)
    r = torch.floor((cfg.bev_range[0] - x) / dx).long()
    c = torch.floor((cfg.bev_range[1] - y) / dy).long()
    ok = front & (r >= 0) & (r < Hf) & (c >= 0) & (c < Wf)                           # (F, S)
    plane = ((b * N + n) * C + k)[:, None].expand_as(r)
    bins = torch.zeros(B * N * C, Hf * Wf, dtype=torch.float32, device=maps.device)
    bins[plane[ok], (r * Wf + c)[ok]] = 1.0
    rad_r, rad_c = int(cfg.ipm_foot_radius / dx), int(cfg.ipm_foot_radius / dy)
    oy = torch.arange(-rad_r, rad_r + 1, device=maps.device, dtype=torch.float32)[:, None] * dx
    ox = torch.arange(-rad_c, rad_c + 1, device=maps.device, dtype=torch.float32)[None, :] * dy
    disc = ((oy ** 2 + ox ** 2) <= cfg.ipm_foot_radius ** 2 + 1e-9).float()[None, None]
    near = F.conv2d(bins.view(B * N * C, 1, Hf, Wf), disc, padding=(rad_r, rad_c)) > 0
    return near.view(B, N, C, Hf, Wf)


def ipm(maps: torch.Tensor, intrinsics: torch.Tensor, ego_SE3_cam: torch.Tensor,
        cfg: DataConfig | None = None, fuse: bool = True, supersample: int | None = None,
        foot: tuple[int, ...] = ()) -> torch.Tensor:
    """Warp perspective per-class maps of every camera onto the BEV ground plane and fuse them.

    Args:
        maps: per-camera, per-class evidence in [0, 1] (one-hot or soft), in the images' pixel grid.
        intrinsics: K of images the size of ``maps`` (scale K with the maps).
        ego_SE3_cam: camera -> ego.
        cfg: grid, IPM range and ``z0``; default ``DataConfig()``.
        fuse: sum over cameras and mask beyond the IPM range (default, ``fuse_cameras``); when False
            return the per-camera warps, masked beyond the IPM range too (their sum over cameras is
            the fused map, so a dropped camera's share can be removed later).
        supersample: sample ``s x s`` points per cell and keep their maximum (default
            ``cfg.ipm_supersample``), so a 0.15 m marking inside a 0.512 m cell is not missed
            between cell centres: a cell's evidence is "some part of the cell shows the class".
        foot: channels of raised classes (``foot_channels(cfg, C)``): their evidence is kept only
            within ``cfg.ipm_foot_radius`` of the class's foot (``foot_mask``). Default none: every
            channel is paint on the ground plane. The foot mask is a hard (non-differentiable) gate.

    Returns:
        BEV evidence.

    Shape:
        - maps: :math:`(B, N, C, h, w)` (a single frame :math:`(N, C, h, w)` is accepted and gives an unbatched result).
        - intrinsics: :math:`(B, N, 3, 3)`, ego_SE3_cam: :math:`(B, N, 4, 4)`.
        - Output: :math:`(B, C, H, W)` when fused, :math:`(B, N, C, H, W)` otherwise, ``(H, W) = cfg.bev_size``.

    Raises:
        ValueError: on shapes that do not match.
    """
    cfg = cfg or DataConfig()
    unbatched = maps.dim() == 4
    if unbatched:
        maps, intrinsics, ego_SE3_cam = maps[None], intrinsics[None], ego_SE3_cam[None]
    _check("maps", maps, (None, None, None, None, None))
    B, N, C, h, w = maps.shape
    _check("intrinsics", intrinsics, (B, N, 3, 3))
    _check("ego_SE3_cam", ego_SE3_cam, (B, N, 4, 4))
    maps = maps.float()
    ss = int(cfg.ipm_supersample if supersample is None else supersample)
    if ss < 1:
        raise ValueError(f"supersample must be >= 1, got {ss}")
    Hb, Wb = cfg.bev_size
    fine = replace(cfg, bev_size=(Hb * ss, Wb * ss)) if ss > 1 else cfg
    grid, visible = project_bev_to_images(fine, intrinsics.float(), ego_SE3_cam.float(), (h, w))
    warped = F.grid_sample(maps.reshape(B * N, C, h, w), grid.reshape(B * N, Hb * ss, Wb * ss, 2).float(),
                           mode="bilinear", padding_mode="zeros", align_corners=False)
    warped = warped * visible.reshape(B * N, 1, Hb * ss, Wb * ss).to(warped.dtype)
    if foot:
        idx = list(foot)
        if min(idx) < 0 or max(idx) >= C:
            raise ValueError(f"foot channels {foot} out of range for C = {C}")
        near = foot_mask(maps[:, :, idx], intrinsics, ego_SE3_cam, cfg, (Hb * ss, Wb * ss))
        warped[:, idx] = warped[:, idx] * near.reshape(B * N, len(idx), Hb * ss, Wb * ss).to(warped.dtype)
    if ss > 1:
        warped = F.max_pool2d(warped, ss)
    warped = warped.reshape(B, N, C, Hb, Wb) * ipm_range_mask(cfg, device=maps.device).to(warped.dtype)
    out = fuse_cameras(warped) if fuse else warped
    return out[0] if unbatched else out


def fuse_cameras(per_camera: torch.Tensor) -> torch.Tensor:
    """The fused prior: per-camera warps summed over the cameras (Eq. 1 of the paper, not clamped).

    Args:
        per_camera: per-camera BEV evidence (``ipm(..., fuse=False)``), already masked beyond the IPM range.

    Shape:
        - per_camera: :math:`(B, N, C, H, W)` (or :math:`(N, C, H, W)`).
        - Output: :math:`(B, C, H, W)` (or :math:`(C, H, W)`).
    """
    return per_camera.sum(-4)


__all__ = ["MIN_DEPTH", "bev_cell_centers", "camera_coverage", "foot_channels", "foot_mask", "fuse_cameras",
           "ground_homography",
           "ipm", "ipm_range_mask",
           "project_bev_to_images", "project_bev_to_pixels"]

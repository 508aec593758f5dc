"""``hgeo prior DIR [--out]``: cache the IPM road-structure maps of a dataset and score them.

For every frame of every split (or ``--split``) the BEV prior (``OpenLaneDataset.compute_prior``)
is written atomically to ``DIR/{split}/{seg}/prior/{ts}.npz`` (``prior_bev`` float16, ``key`` the
config hash; ``OpenLaneDataset`` reads it back when the key matches). The cells inside the IPM
range are compared with the reference BEV raster: ``simdata.bev_raster.read_bev`` of
``bev/{ts}.png`` when it exists (resampled to the BEV grid: a cell is occupied when any raster
pixel inside it is), otherwise a raster of the frame's ``-ls.json`` (``reference_bev``).
A cell is predicted occupied when its evidence is > 0.5. Per-class IoU (summed over frames) goes
to stdout and ``--out/prior_iou.json``; ``--out/prior_compare.png`` shows one frame.
"""

from __future__ import annotations

import argparse
import io
import json
import sys
from pathlib import Path

import cv2
import numpy as np
import torch

from hgeo.data.config import DataConfig, PriorConfig

#: raster channels of simdata's BEV raster (``bev/{ts}.png``), in order
RASTER_CHANNELS = ("divider", "road_boundary", "ped_crossing", "stop_line")
FINE = 4  # reference raster sub-cells per BEV cell (0.128 m at the default grid)
MARKING_WIDTH = 0.15
STOP_LINE_WIDTH = 0.4


def _to_px(pts: np.ndarray, cfg: DataConfig, s: int) -> np.ndarray:
    dx, dy = cfg.cell_size
    r = (cfg.bev_range[0] - pts[:, 0]) / (dx / s)
    c = (cfg.bev_range[1] - pts[:, 1]) / (dy / s)
    return np.round(np.stack([c, r], -1) * 16).astype(np.int32)  # cv2 shift=4


def reference_from_ls(ls: dict, cfg: DataConfig, edges_are_dividers: bool = False) -> dict[str, np.ndarray]:
    """Rasterise a ``-ls.json`` annotation on a FINE x finer grid: dividers (solid/dashed lanelines,
    drawn continuous: the dash phase is not in the annotation), road boundaries (area category 2),
    ped crossings (area category 1, filled) and stop lines. Returns {category: (H*FINE, W*FINE) bool}."""
    H, W = cfg.bev_size
    shape = (H * FINE, W * FINE)
    px = cfg.cell_size[0] / FINE
    out = {k: np.zeros(shape, np.uint8) for k in RASTER_CHANNELS}
    ann = ls.get("annotation") or {}
    thick = lambda w: max(1, round(w / px))
    seen = set()
    for seg in ann.get("lane_segment", []):
        for side in ("left", "right"):
            if int(seg.get(f"{side}_laneline_type", 0)) == 0:
                continue
            pts = np.asarray(seg[f"{side}_laneline"], np.float64)
            key = tuple(np.round(pts[[0, -1], :2], 2).ravel())
            if key in seen:
                continue
            seen.add(key)
            cv2.polylines(out["divider"], [_to_px(pts, cfg, FINE)], False, 1, thick(MARKING_WIDTH), cv2.LINE_8, 4)
    for area in ann.get("area", []):
        pts = _to_px(np.asarray(area["points"], np.float64), cfg, FINE)
        if int(area["category"]) == 1:
            cv2.fillPoly(out["ped_crossing"], [pts], 1, cv2.LINE_8, 4)
        else:
            cv2.polylines(out["road_boundary"], [pts], False, 1, thick(MARKING_WIDTH), cv2.LINE_8, 4)
    for sl in ann.get("stop_line", []):
        cv2.polylines(out["stop_line"], [_to_px(np.asarray(sl["points"], np.float64), cfg, FINE)], False, 1,
                      thick(STOP_LINE_WIDTH), cv2.LINE_8, 4)
    # lanelines along a road boundary are the boundary, not a divider (the vectormap rule)
    r = max(1, round(0.5 / px))
    near = cv2.dilate(out["road_boundary"], cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * r + 1, 2 * r + 1)))
    if not edges_are_dividers:  # legacy renders paint edge lines as plain "lane_marking"
        out["divider"][near > 0] = 0
    return {k: v.astype(bool) for k, v in out.items()}


def _pool_any(fine: np.ndarray, cfg: DataConfig) -> np.ndarray:
    """(h, w) bool raster covering the BEV range -> (H, W) bool: a cell is set when any pixel in it is."""
    H, W = cfg.bev_size
    t = torch.from_numpy(fine.astype(np.float32))[None, None]
    return (torch.nn.functional.adaptive_max_pool2d(t, (H, W))[0, 0] > 0).numpy()


def reference_bev(root: Path, token: tuple[str, str, str], cfg: DataConfig) -> np.ndarray:
    """Reference occupancy (C, H, W) bool over ``cfg.prior.classes`` (unknown categories: all False).

    From ``bev/{ts}.png`` via ``simdata.bev_raster.read_bev`` when present, else from ``-ls.json``.
    The raster is assumed to cover the BEV range (row 0 front, column 0 left); a raster of a
    different metric extent is cropped/resampled by its resolution when ``read_bev`` reports it.
    """
    split, seg, ts = token
    png = root / split / seg / "bev" / f"{ts}.png"
    layers: dict[str, np.ndarray] | None = None
    if png.exists():
        try:
            from simdata.bev_raster import read_bev  # written by the rendering engineer
            r = read_bev(png)
            arr = np.asarray(r[0] if isinstance(r, tuple) else r)
            if arr.ndim == 3 and arr.shape[-1] == len(RASTER_CHANNELS) and arr.shape[0] != len(RASTER_CHANNELS):
                arr = np.moveaxis(arr, -1, 0)
            layers = {k: _crop_raster(arr[i] > 0, cfg) for i, k in enumerate(RASTER_CHANNELS)}
        except ImportError:
            layers = None
    if layers is None:
        ls = json.loads((root / split / seg / "info" / f"{ts}-ls.json").read_text())
        legacy = "road_boundary" not in _classes(root)
        layers = {k: _pool_any(v, cfg) for k, v in reference_from_ls(ls, cfg, legacy).items()}
    H, W = cfg.bev_size
    cats = {"divider_dashed": "divider", "divider_solid": "divider"}
    return np.stack([layers.get(cats.get(c, c), np.zeros((H, W), bool)) for c in cfg.prior.classes])


def _classes(root: Path) -> dict:
    from hgeo.data.dataset import _manifest_classes
    return _manifest_classes(str(root))


RASTER_RES = 0.25  # m/px of simdata's BEV raster


def _crop_raster(layer: np.ndarray, cfg: DataConfig) -> np.ndarray:
    """A 0.25 m/px raster centred on the ego (row 0 front, column 0 left) -> (H, W) occupancy of the BEV grid."""
    h, w = layer.shape
    ex, ey = h * RASTER_RES / 2, w * RASTER_RES / 2
    r0 = round((ex - cfg.bev_range[0]) / RASTER_RES)
    c0 = round((ey - cfg.bev_range[1]) / RASTER_RES)
    nh, nw = round(2 * cfg.bev_range[0] / RASTER_RES), round(2 * cfg.bev_range[1] / RASTER_RES)
    canvas = np.zeros((nh, nw), bool)
    rs, cs = max(r0, 0), max(c0, 0)
    sub = layer[rs: rs + nh, cs: cs + nw]
    canvas[rs - r0: rs - r0 + sub.shape[0], cs - c0: cs - c0 + sub.shape[1]] = sub
    return _pool_any(canvas, cfg)


def iou_counts(pred: np.ndarray, ref: np.ndarray, mask: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per-class (intersection, union) cell counts inside ``mask``; pred (C,H,W) bool, ref (C,H,W) bool."""
    p, r = pred & mask, ref & mask
    return (p & r).sum((1, 2)), (p | r).sum((1, 2))


def _atomic_npz(path: Path, **arrays) -> None:
    from simdata.writer import atomic_write_bytes
    buf = io.BytesIO()
    np.savez_compressed(buf, **arrays)
    atomic_write_bytes(path, buf.getvalue())


def compare_png(path: Path, prior: np.ndarray, ref: np.ndarray, classes, cfg: DataConfig, title: str) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from hgeo.ipm import ipm_range_mask
    from simdata.writer import atomic_write_bytes

    mask = ipm_range_mask(cfg).numpy()
    C = len(classes)
    fig, axes = plt.subplots(2, C, figsize=(2.2 * C, 8.5), squeeze=False)
    ext = [cfg.bev_range[1], -cfg.bev_range[1], -cfg.bev_range[0], cfg.bev_range[0]]
    for c, name in enumerate(classes):
        for row, (img, lab) in enumerate([(prior[c], "IPM"), (ref[c] & mask, "raster")]):
            ax = axes[row, c]
            ax.imshow(img, cmap="magma", vmin=0, vmax=1, extent=ext)
            ax.contour(np.flipud(mask), [0.5], colors="c", linewidths=0.5, extent=ext)
            ax.set_title(f"{lab}: {name}", fontsize=8)
            ax.tick_params(labelsize=6)
    fig.suptitle(title, fontsize=8)
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110)
    plt.close(fig)
    atomic_write_bytes(path, buf.getvalue())


def compute(root: Path, cfg: DataConfig, splits: list[str] | None = None, out: Path | None = None,
            write_cache: bool = True, png_token: int = 0, log=print) -> dict:
    """Cache priors of every frame and return ``{"classes", "iou", "frames", "source"}``."""
    from hgeo.data.dataset import OpenLaneDataset, prior_cache_key, prior_cache_path
    from hgeo.ipm import ipm_range_mask

    dd = json.loads((root / "data_dict_subset_B.json").read_text())
    splits = splits or sorted(dd)
    mask = ipm_range_mask(cfg).numpy()
    C = len(cfg.prior.classes)
    inter, union = np.zeros(C), np.zeros(C)
    n, first = 0, None
    for split in splits:
        ds = OpenLaneDataset(root, split, cfg, with_images=False)
        for i, token in enumerate(ds.tokens):
            prior = ds.compute_prior(i).numpy()
            if write_cache:
                _atomic_npz(prior_cache_path(root, *token), prior_bev=prior.astype(np.float16),
                            key=np.array(prior_cache_key(cfg)))
            ref = reference_bev(root, token, cfg)
            a, b = iou_counts(prior > 0.5, ref, mask)
            inter += a
            union += b
            if n == png_token:
                first = (token, prior, ref)
            n += 1
    iou = {c: (float(inter[k] / union[k]) if union[k] else None) for k, c in enumerate(cfg.prior.classes)}
    res = {"source": cfg.prior.source, "classes": list(cfg.prior.classes), "iou": iou, "frames": n,
           "ipm_range": list(cfg.ipm_range)}
    if out is not None:
        from simdata.writer import atomic_write_json
        out.mkdir(parents=True, exist_ok=True)
        atomic_write_json(out / "prior_iou.json", res, indent=1)
        if first is not None:
            tok, prior, ref = first
            compare_png(out / "prior_compare.png", prior, ref, cfg.prior.classes, cfg,
                        f"{'/'.join(tok)}  prior.source={cfg.prior.source}  IoU "
                        + ", ".join(f"{c}={v:.2f}" if v is not None else f"{c}=-" for c, v in iou.items()))
    for c, v in iou.items():
        log(f"  {c:14s} IoU {'-' if v is None else f'{v:.3f}'}")
    return res


def add_prior(sub) -> argparse.ArgumentParser:
    """Register ``hgeo prior`` on an argparse subparsers object."""
    p = sub.add_parser("prior", help="cache IPM road-structure priors of a dataset and score them vs the BEV raster")
    p.add_argument("dir", type=Path, help="dataset folder (simdata generate --out)")
    p.add_argument("--out", type=Path, default=None, help="folder for prior_iou.json and prior_compare.png "
                                                          "(default DIR/prior_report)")
    p.add_argument("--split", action="append", default=None, help="split(s) to process (default: all)")
    p.add_argument("--source", choices=["gt", "noisy"], default="noisy", help="prior source (default noisy)")
    p.add_argument("--target-miou", type=float, default=PriorConfig.target_miou)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--classes", default=",".join(PriorConfig.classes), help="comma-separated categories")
    p.add_argument("--z0", type=float, default=0.0)
    p.add_argument("--no-cache", action="store_true", help="score only, write no prior/*.npz")
    p.set_defaults(func=run_prior)
    return p


def run_prior(args: argparse.Namespace) -> int:
    if not (args.dir / "data_dict_subset_B.json").exists():
        print(f"hgeo prior: {args.dir} has no data_dict_subset_B.json", file=sys.stderr)
        return 2
    try:
        cfg = DataConfig(z0=args.z0, prior=PriorConfig(source=args.source, target_miou=args.target_miou,
                                                       seed=args.seed, classes=tuple(args.classes.split(","))))
    except ValueError as e:
        print(f"hgeo prior: {e}", file=sys.stderr)
        return 2
    out = args.out or args.dir / "prior_report"
    print(f"hgeo prior: {args.dir} source={cfg.prior.source}")
    res = compute(args.dir, cfg, args.split, out, write_cache=not args.no_cache)
    print(f"{res['frames']} frames; wrote {out}/prior_iou.json, {out}/prior_compare.png")
    return 0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="hgeo")
    add_prior(ap.add_subparsers(dest="cmd", required=True))
    args = ap.parse_args(argv)
    return args.func(args)


if __name__ == "__main__":
    sys.exit(main())

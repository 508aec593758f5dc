"""The IPM road-structure prior of a dataset, cached and scored (what ``hgeo prior DIR [--out]`` runs).

For every frame of every split (or ``--split``) the BEV prior (``OpenLaneDataset.compute_prior``)
is written atomically to ``DIR/{split}/{seg}/prior/{ts}.npz`` (``prior_cams`` the per-camera warps
and ``prior_bev`` their sum, float16, ``key`` the config hash; ``OpenLaneDataset`` reads it back when
the key matches; ``cache_priors`` writes the keyed ``prior/{key}/{ts}.npz`` instead, one file per prior
config, for ``hgeo experiment prepare``). The cells inside the IPM
range that some camera images (``hgeo.data.ipm.camera_coverage``: the blind area around the car is
not scored) are compared with the reference BEV raster: ``hgeo.dataformat.read_bev`` of
``bev/{ts}.png`` when it exists (resampled to the BEV grid: a cell is occupied when a raster
pixel whose centre lies in it is), otherwise a raster of the frame's ``-ls.json`` (``reference_bev``).
A cell is predicted occupied when its evidence is > 0.5. Per-class IoU (summed over frames) goes
to stdout and ``--out/prior_iou.json``; ``--out/prior_compare.png`` shows one frame. With depth
images a second score, ``iou_observed``, keeps only the cells some camera actually sees (no
vehicle or pole in front: `observed_cells`), which separates IPM geometry from occlusion.
"""

from __future__ import annotations

import io
import json
from pathlib import Path

import numpy as np
import torch

from hgeo.data.config import DataConfig
from hgeo.dataformat import PRIOR_CLASSES

#: raster channels of simdata's BEV raster (``bev/{ts}.png``), in order
FINE = 4  # reference raster pixels per BEV cell side without a bev/ PNG (0.128 m at the default grid)


def _pool_any(fine: np.ndarray, cfg: DataConfig) -> np.ndarray:
    """(h, w) bool raster covering the BEV range -> (H, W) bool: a cell is set when a raster pixel
    whose **centre** lies in it is set. Every pixel belongs to exactly one cell, so a line one pixel
    wide never spills into the neighbouring cell (``h / H`` need not be an integer)."""
    H, W = cfg.bev_size
    h, w = fine.shape
    if h < H or w < W:
        raise ValueError(f"reference raster {fine.shape} is coarser than the BEV grid {(H, W)}")
    rows = np.searchsorted((np.arange(h) + 0.5) * H / h, np.arange(H), side="left")
    cols = np.searchsorted((np.arange(w) + 0.5) * W / w, np.arange(W), side="left")
    f = fine.astype(np.uint8)
    return np.maximum.reduceat(np.maximum.reduceat(f, rows, axis=0), cols, axis=1) > 0


def reference_bev(root: Path, token: tuple[str, str, str], cfg: DataConfig) -> np.ndarray | None:
    """Reference occupancy (C, H, W) bool over ``cfg.prior.classes`` (unknown categories: all False).

    From ``bev/{ts}.png`` (``hgeo.dataformat.read_bev``: the rendered marking footprints) when
    present, else ``hgeo.dataformat.rasterize`` of the frame's ``-ls.json`` at a quarter of the
    BEV cell; either is pooled onto the BEV grid by `_pool_any`. None when the frame has neither
    (the official subset_B release ships no ``-ls.json``): nothing to score against.
    """
    from hgeo.dataformat import bev_path, ls_info_path, rasterize, read_bev, segment_dir

    split, seg, ts = token
    png = bev_path(segment_dir(root, split, seg), ts)
    if png.exists():
        arr = read_bev(png)
        layers = {k: _crop_raster(arr[i] > 0, cfg) for i, k in enumerate(PRIOR_CLASSES)}
    else:
        path = ls_info_path(segment_dir(root, split, seg), ts)
        if not path.exists():
            return None
        ls = json.loads(path.read_text())
        (bx, by), res = cfg.bev_range, cfg.cell_size[0] / FINE
        arr = rasterize(ls.get("annotation") or {}, resolution=res, x_range=(-bx, bx), y_range=(-by, by))
        layers = {k: _pool_any(arr[i] > 0, cfg) for i, k in enumerate(PRIOR_CLASSES)}
    H, W = cfg.bev_size
    cats = {"divider_dashed": "divider", "divider_solid": "divider"}
    return np.stack([layers.get(cats.get(c, c), np.zeros((H, W), bool)) for c in cfg.prior.classes])


def _crop_raster(layer: np.ndarray, cfg: DataConfig) -> np.ndarray:
    """A simdata BEV raster layer (``simdata.bev_raster`` extent, row 0 front, column 0 left, any
    resolution) -> (H, W) occupancy of the BEV grid of ``cfg`` (cropped or zero-padded to its range)."""
    from hgeo.dataformat import X_RANGE, Y_RANGE, raster_resolution

    res = raster_resolution(layer.shape)
    r0 = round((X_RANGE[1] - cfg.bev_range[0]) / res)
    c0 = round((Y_RANGE[1] - cfg.bev_range[1]) / res)
    nh, nw = round(2 * cfg.bev_range[0] / res), round(2 * cfg.bev_range[1] / res)
    canvas = np.zeros((nh, nw), bool)
    rs, cs = max(r0, 0), max(c0, 0)
    sub = layer[rs: rs + nh, cs: cs + nw]
    canvas[rs - r0: rs - r0 + sub.shape[0], cs - c0: cs - c0 + sub.shape[1]] = sub
    return _pool_any(canvas, cfg)


def frame_calibration(meta: dict, cameras: tuple[str, ...] | None = None,
                      ) -> tuple[torch.Tensor, torch.Tensor, tuple[int, int]]:
    """``(K (1, N, 3, 3), ego_SE3_cam (1, N, 4, 4), (h, w))`` of a frame JSON's ``cameras`` (default: all
    of its ``sensor`` table, front camera first); ``(h, w)`` is the front camera's image size on disk.

    Every K is scaled to that one size (``diag(w / w_i, h / h_i, 1) K_i``, the image size ``(h_i, w_i)``
    being ``2 * (cy, cx)``), so ``camera_coverage`` sees each camera's whole image even where sizes
    differ (subset_A's portrait ``ring_front_center`` beside landscape cameras)."""
    from hgeo.data.dataset import ego_SE3_cam_of
    from hgeo.dataformat import frame_cameras

    cams = [meta["sensor"][c] for c in (cameras or frame_cameras(meta))]
    Ks = np.stack([np.asarray(c["intrinsic"]["K"], np.float64) for c in cams])
    h, w = 2 * Ks[0, 1, 2], 2 * Ks[0, 0, 2]
    Ks = np.stack([np.diag([w / (2 * k[0, 2]), h / (2 * k[1, 2]), 1.0]) @ k for k in Ks])
    K = torch.tensor(Ks, dtype=torch.float64)[None]
    T = torch.tensor(np.stack([ego_SE3_cam_of(c) for c in cams]), dtype=torch.float64)[None]
    return K, T, (round(h), round(w))


OCCLUSION_SLACK = 0.9  # a ground point is observed when the rendered depth there is >= 0.9 x its own depth


def observed_cells(depths: list[np.ndarray], K: torch.Tensor, T: torch.Tensor, cfg: DataConfig) -> np.ndarray:
    """(H, W) bool: BEV cells whose ground-plane centre some camera actually sees — the rendered
    depth at its pixel is at least ``OCCLUSION_SLACK`` times the point's own depth (no vehicle, pole
    or building in front), or 0 (sky: nothing at all in front).

    Args:
        depths: per camera, (h, w) z-depth in metres (``hgeo.dataformat.read_depth``), any size:
            K is scaled from the calibrated image size to it.
        K, T: ``frame_calibration`` of the frame (``(1, N, 3, 3)``, ``(1, N, 4, 4)``).
    """
    from hgeo.data.ipm import MIN_DEPTH, project_bev_to_pixels

    uv, z = project_bev_to_pixels(cfg, K, T)
    seen = np.zeros(cfg.bev_size, bool)
    for n, depth in enumerate(depths):
        h, w = depth.shape
        sx, sy = w / (2 * float(K[0, n, 0, 2])), h / (2 * float(K[0, n, 1, 2]))
        zn = z[0, n].numpy()
        u = np.floor(uv[0, n, ..., 0].numpy() * sx).astype(np.int64)
        v = np.floor(uv[0, n, ..., 1].numpy() * sy).astype(np.int64)
        ok = (zn > MIN_DEPTH) & (u >= 0) & (u < w) & (v >= 0) & (v < h)
        d = np.zeros(cfg.bev_size, np.float32)
        d[ok] = depth[v[ok], u[ok]]
        seen |= ok & ((d >= OCCLUSION_SLACK * zn) | (d == 0))
    return seen


def read_depths(seg_dir: Path, ts: str, cameras: tuple[str, ...]) -> list[np.ndarray] | None:
    """The ``depth/{CAM}/{ts}.png`` of a frame's ``cameras`` in metres, camera order; None when one is
    missing (the official release has no depth)."""
    from hgeo.dataformat import read_depth

    out = []
    for cam in cameras:
        depth = read_depth(seg_dir, ts, cam)
        if depth is None:
            return None
        out.append(depth)
    return out


def iou_counts(pred: np.ndarray, ref: np.ndarray, mask: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per-class (intersection, union) cell counts inside ``mask``; pred (C,H,W) bool, ref (C,H,W) bool."""
    p, r = pred & mask, ref & mask
    return (p & r).sum((1, 2)), (p | r).sum((1, 2))


def _atomic_npz(path: Path, **arrays) -> None:
    from hgeo.dataformat import atomic_write
    buf = io.BytesIO()
    np.savez_compressed(buf, **arrays)
    atomic_write(path, buf.getvalue())


def write_prior_cache(path: Path, cams: np.ndarray, cfg: DataConfig) -> None:
    """One frame's cache file, atomically: ``prior_cams`` (N, C, H, W) and ``prior_bev`` (their sum) as
    float16, and ``key`` (``prior_cache_key(cfg)``)."""
    from hgeo.data.dataset import prior_cache_key

    _atomic_npz(path, prior_bev=cams.sum(0).astype(np.float16), prior_cams=cams.astype(np.float16),
                key=np.array(prior_cache_key(cfg)))


def cache_priors(root: Path, cfg: DataConfig, splits: list[str] | None = None, *, progress: bool = False,
                 desc: str = "prior") -> dict:
    """Write the keyed cache ``{split}/{seg}/prior/{key}/{ts}.npz`` (``key = prior_cache_key(cfg)``) of
    every frame of ``splits`` (default: all of the index) whose cache is missing, unreadable or stale;
    frames whose cache is valid are kept as they are (same bytes). No scoring.

    Args:
        progress: a tqdm bar over the frames to write, labelled ``desc``.

    Returns:
        ``{"key", "written", "kept"}``: the cache key and the frame counts.
    """
    from tqdm import tqdm

    from hgeo.data.dataset import OpenLaneDataset, prior_cache_key, prior_cache_path, prior_cache_valid
    from hgeo.dataformat import read_index

    index = read_index(root, cfg.subset)
    key = prior_cache_key(cfg)
    todo, total = [], 0
    for split in splits or sorted(index.splits):
        ds = OpenLaneDataset(root, split, cfg, subset=index.subset, with_images=False)
        total += len(ds)
        todo += [(ds, i) for i, token in enumerate(ds.tokens)
                 if not prior_cache_valid(prior_cache_path(root, *token, key), key)]
    for ds, i in tqdm(todo, desc=desc, disable=not progress, leave=False):
        write_prior_cache(prior_cache_path(root, *ds.tokens[i], key), ds.compute_prior_cams(i).numpy(), cfg)
    return {"key": key, "written": len(todo), "kept": total - len(todo)}


def compare_png(path: Path, prior: np.ndarray, ref: np.ndarray, mask: np.ndarray, classes, cfg: DataConfig,
                title: str) -> None:
    """IPM evidence (top row) and reference raster (bottom row) per class; the cyan contour is
    the scored region ``mask`` (H, W) bool."""
    panels_png(path, [("IPM", prior, None), ("raster", ref & mask, None)], mask, classes, cfg, title)


def panels_png(path: Path, rows: list, mask: np.ndarray, classes, cfg: DataConfig, title: str) -> None:
    """One row of BEV panels per ``(label, layers (C, H, W), notes)`` of ``rows``, one column per class;
    ``notes``, None or C strings, is a second title line per panel. The cyan contour is ``mask`` (H, W)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from simdata.files import atomic_write_figure

    C = len(classes)
    fig, axes = plt.subplots(len(rows), C, figsize=(2.2 * C, 4.25 * len(rows)), squeeze=False)
    ext = [cfg.bev_range[1], -cfg.bev_range[1], -cfg.bev_range[0], cfg.bev_range[0]]
    for row, (lab, layers, notes) in enumerate(rows):
        for c, name in enumerate(classes):
            ax = axes[row, c]
            ax.imshow(np.asarray(layers[c], np.float32), cmap="magma", vmin=0, vmax=1, extent=ext)
            ax.contour(np.flipud(mask), [0.5], colors="c", linewidths=0.5, extent=ext)
            ax.set_title(f"{lab}: {name}" + (f"\n{notes[c]}" if notes else ""), fontsize=8)
            ax.tick_params(labelsize=6)
    fig.suptitle(title, fontsize=8)
    fig.tight_layout()
    atomic_write_figure(path, fig, dpi=110)


def compute(root: Path, cfg: DataConfig, splits: list[str] | None = None, out: Path | None = None,
            write_cache: bool = True, png_token: int = 0, log=print) -> dict:
    """Cache priors of every frame and return ``{"classes", "iou", "frames", "scored_frames", "source"}``.

    The IoU is pooled over the frames that have a reference (``reference_bev``); ``None`` per class
    where none has (``scored_frames`` 0: the official subset_B release)."""
    from hgeo.data.dataset import OpenLaneDataset, prior_cache_path
    from hgeo.data.ipm import camera_coverage, ipm_range_mask
    from hgeo.dataformat import read_index

    index = read_index(root, cfg.subset)
    splits = splits or sorted(index.splits)
    mask = ipm_range_mask(cfg).numpy()
    C = len(cfg.prior.classes)
    inter, union = np.zeros(C), np.zeros(C)
    inter_obs, union_obs, observed_frames = np.zeros(C), np.zeros(C), 0
    n, scored, first = 0, 0, None
    for split in splits:
        ds = OpenLaneDataset(root, split, cfg, subset=index.subset, with_images=False)
        for i, token in enumerate(ds.tokens):
            meta = ds.info(i)
            cams = ds.compute_prior_cams(i, meta).numpy()
            prior = cams.sum(0)
            if write_cache:
                write_prior_cache(prior_cache_path(root, *token), cams, cfg)
            ref = reference_bev(root, token, cfg)
            n += 1
            if ref is None:
                continue
            K, T, hw = frame_calibration(meta, ds.cameras)
            seen = mask & camera_coverage(K, T, hw, cfg)[0].numpy()
            a, b = iou_counts(prior > 0.5, ref, seen)
            inter += a
            union += b
            depths = read_depths(root / token[0] / token[1], token[2], ds.cameras)
            if depths is not None:
                a, b = iou_counts(prior > 0.5, ref, seen & observed_cells(depths, K, T, cfg))
                inter_obs += a
                union_obs += b
                observed_frames += 1
            if scored == png_token:
                first = (token, prior, ref, seen)
            scored += 1
    iou = {c: (float(inter[k] / union[k]) if union[k] else None) for k, c in enumerate(cfg.prior.classes)}
    iou_obs = ({c: (float(inter_obs[k] / union_obs[k]) if union_obs[k] else None)
                for k, c in enumerate(cfg.prior.classes)} if observed_frames == scored and scored else None)
    res = {"source": cfg.prior.source, "classes": list(cfg.prior.classes), "iou": iou, "iou_observed": iou_obs,
           "frames": n, "scored_frames": scored, "subset": index.subset, "ipm_range": list(cfg.ipm_range)}
    if out is not None:
        from hgeo.dataformat import atomic_write_json
        out.mkdir(parents=True, exist_ok=True)
        atomic_write_json(out / "prior_iou.json", res, indent=1)
        if first is not None:
            tok, prior, ref, seen = first
            compare_png(out / "prior_compare.png", prior, ref, seen, cfg.prior.classes, cfg,
                        f"{'/'.join(tok)}  prior.source={cfg.prior.source}  IoU "
                        + ", ".join(f"{c}={v:.2f}" if v is not None else f"{c}=-" for c, v in iou.items()))
    fmt = lambda v: "-" if v is None else f"{v:.3f}"
    for c, v in iou.items():
        log(f"  {c:14s} IoU {fmt(v)}" + (f"   observed cells {fmt(iou_obs[c])}" if iou_obs else ""))
    return res


def learned_against_oracle(root: Path, segmenter: Path, splits: list[str] | None = None,
                           cfg: DataConfig | None = None, oracle: dict | None = None) -> dict:
    """BEV IoU of the learned prior (the segmenter checkpoint ``segmenter``) beside the oracle's.

    Both priors are scored by `compute` on the same frames of ``root``'s ``splits`` (no cache is
    written); ``cfg`` gives the grid and classes (default ``DataConfig()``), its ``prior.source`` and
    ``prior.segmenter`` are set here. ``oracle``, a `compute` result of an earlier call on the same
    frames, is reused instead of being computed again.

    Returns:
        ``{"oracle", "learned"}``: the two `compute` results; ``"ratio"`` and ``"ratio_observed"``:
        per class learned / oracle IoU over covered cells and over observed cells (None where the
        oracle's is 0 or missing); ``"oracle_ms_per_frame"`` and ``"learned_ms_per_frame"``: the
        wall time of each prior per frame, IPM included (None for a reused oracle).
    """
    import dataclasses
    import time

    cfg = cfg or DataConfig()

    def run(source: str, ckpt: str) -> tuple[dict, float]:
        c = dataclasses.replace(cfg, prior=dataclasses.replace(cfg.prior, source=source, segmenter=ckpt))
        t0 = time.perf_counter()
        res = compute(root, c, splits, write_cache=False, log=lambda *_: None)
        return res, round(1000 * (time.perf_counter() - t0) / max(res["frames"], 1), 1)

    oracle_ms = None
    if oracle is None:
        oracle, oracle_ms = run("gt", cfg.prior.segmenter)
    learned, learned_ms = run("learned", str(segmenter))

    def ratio(key: str) -> dict:
        lo, ll = oracle.get(key) or {}, learned.get(key) or {}
        return {c: (ll[c] / lo[c] if lo.get(c) and ll.get(c) is not None else None) for c in oracle["classes"]}

    return {"oracle": oracle, "learned": learned, "ratio": ratio("iou"), "ratio_observed": ratio("iou_observed"),
            "oracle_ms_per_frame": oracle_ms, "learned_ms_per_frame": learned_ms}


def unrendered(root: Path, splits: list[str] | None, source: str, subset: str = "") -> str | None:
    """Why ``root`` cannot give ``source`` priors (no index, a split missing, a segment without the
    images, no semantic class table), or None."""
    from hgeo.dataformat import read_index

    try:
        index = read_index(root, subset)
    except ValueError as e:
        return " ".join(str(e).split())
    for split in splits or sorted(index.splits):
        if split not in index.splits:
            return f"--split {split}: not in {index.path} (it has {', '.join(sorted(index.splits))})"
        for seg in sorted(index.splits[split]) if source != "none" else ():
            if source == "learned":  # the segmenter reads the camera images only
                if not (root / split / seg / "image").is_dir():
                    return f"{root / split / seg} has no camera images (image/), which --source learned needs"
            elif not (root / split / seg / "semantic").is_dir():
                table = "" if _has_classes(root) else (f" and {root} no semantic class table (manifest.json "
                                                       "semantic_classes)")
                return (f"{root / split / seg} has no rendered semantic images (semantic/){table}, which "
                        f"--source {source} needs: pass --source none or --source learned --segmenter "
                        "SEG/last.pt, or generate the data with rendering")
    if source in ("gt", "noisy") and not _has_classes(root):
        return (f"{root / 'manifest.json'}: no semantic_classes table (or no manifest at all), which --source {source} "
                "needs to read the semantic/ labels: pass --source learned --segmenter SEG/last.pt, or --source none")
    return None


def _has_classes(root: Path) -> bool:
    from hgeo.dataformat import semantic_classes

    try:
        return semantic_classes(root) is not None
    except ValueError:
        return False

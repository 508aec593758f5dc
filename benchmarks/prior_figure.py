"""One frame's road-structure prior, learned against oracle, beside the reference raster (a PNG).

    .venv/bin/python benchmarks/prior_figure.py --data DATA --segmenter SEG/last.pt --out FIG.png
        [--split val] [--frame N]

Rows: the oracle prior (``prior.source = "gt"``: the rendered labels, warped), the learned prior
(``"learned"``: the segmenter's maps of the camera images, warped by the same IPM) and the BEV
reference raster (``hgeo.prior_score.reference_bev``); one column per prior class. Each prior
panel's title gives that frame's IoU against the raster over the covered cells inside the IPM
range (the cyan contour), scored as ``hgeo.prior_score`` scores whole splits. Without ``--frame``
the frame is the split's one whose covered raster holds the most crossing and stop-line cells (a
junction in view).
"""

from __future__ import annotations

import argparse
import dataclasses
from pathlib import Path

import numpy as np


def busiest_frame(root: Path, split: str, cfg) -> int:
    """Index of the frame of ``split`` whose reference raster holds the most ped_crossing and stop_line
    cells inside the covered IPM range."""
    from hgeo.data.dataset import OpenLaneDataset
    from hgeo.data.ipm import camera_coverage, ipm_range_mask
    from hgeo.prior_score import frame_calibration, reference_bev

    ds = OpenLaneDataset(root, split, cfg, with_images=False)
    rare = [k for k, c in enumerate(cfg.prior.classes) if c in ("ped_crossing", "stop_line")]
    inside = ipm_range_mask(cfg).numpy()
    counts = []
    for i, token in enumerate(ds.tokens):
        ref = reference_bev(root, token, cfg)
        if ref is None:
            counts.append(-1)
            continue
        K, T, hw = frame_calibration(ds.info(i), ds.cameras)
        counts.append(int((ref[rare] & inside & camera_coverage(K, T, hw, cfg)[0].numpy()).sum()))
    return int(np.argmax(counts))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--data", type=Path, required=True)
    ap.add_argument("--segmenter", type=Path, required=True, help="segmenter checkpoint (hgeo segmenter train)")
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--split", default="val")
    ap.add_argument("--frame", type=int, help="index of the frame in the split, file order (default: the "
                    "frame with the most crossing and stop-line cells in view)")
    args = ap.parse_args(argv)

    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from hgeo.data.config import DataConfig
    from hgeo.data.dataset import OpenLaneDataset
    from hgeo.data.ipm import camera_coverage, ipm_range_mask
    from hgeo.prior_score import frame_calibration, iou_counts, reference_bev
    from simdata.files import atomic_write_figure

    base = DataConfig()
    if args.frame is None:
        args.frame = busiest_frame(args.data, args.split, base)
    priors = {}
    for source in ("gt", "learned"):
        cfg = dataclasses.replace(base, prior=dataclasses.replace(base.prior, source=source, cache=False,
                                                                  segmenter=str(args.segmenter)))
        ds = OpenLaneDataset(args.data, args.split, cfg, with_images=False)
        if not 0 <= args.frame < len(ds):
            ap.error(f"--frame {args.frame}: {args.data}/{args.split} has {len(ds)} frames")
        meta = ds.info(args.frame)
        priors[source] = ds.compute_prior(args.frame, meta).numpy()
    token = ds.tokens[args.frame]
    ref = reference_bev(args.data, token, base)
    if ref is None:
        ap.error(f"{args.data}/{'/'.join(token)}: no bev/ raster or -ls.json to compare against")
    K, T, hw = frame_calibration(meta, ds.cameras)
    mask = ipm_range_mask(base).numpy() & camera_coverage(K, T, hw, base)[0].numpy()

    classes = base.prior.classes
    ext = [base.bev_range[1], -base.bev_range[1], -base.bev_range[0], base.bev_range[0]]
    fig, axes = plt.subplots(3, len(classes), figsize=(2.3 * len(classes), 11), squeeze=False)
    rows = [("oracle", priors["gt"]), ("learned", priors["learned"]), ("raster", ref & mask)]
    for r, (label, layers) in enumerate(rows):
        for c, name in enumerate(classes):
            ax = axes[r, c]
            ax.imshow(np.asarray(layers[c], np.float32), cmap="magma", vmin=0, vmax=1, extent=ext)
            ax.contour(np.flipud(mask), [0.5], colors="c", linewidths=0.5, extent=ext)
            title = f"{label}: {name}"
            if label != "raster":
                inter, union = iou_counts(layers > 0.5, ref, mask)
                title += f"\nIoU {inter[c] / union[c]:.2f}" if union[c] else "\nIoU -"
            ax.set_title(title, fontsize=8)
            ax.tick_params(labelsize=6)
    fig.suptitle(f"{'/'.join(token)}: oracle and learned prior against the BEV raster (segmenter {args.segmenter.parent.name})", fontsize=8)
    fig.tight_layout()
    atomic_write_figure(args.out, fig, dpi=110)
    print(args.out)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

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


def covered(meta: dict, cameras, cfg) -> np.ndarray:
    """(H, W) bool: the BEV cells inside the IPM range that some camera of the frame images (the cells
    ``hgeo.prior_score`` scores)."""
    from hgeo.data.ipm import camera_coverage, ipm_range_mask
    from hgeo.prior_score import frame_calibration

    K, T, hw = frame_calibration(meta, cameras)
    return ipm_range_mask(cfg).numpy() & camera_coverage(K, T, hw, cfg)[0].numpy()


def busiest_frame(root: Path, split: str, cfg) -> int:
    """Index of the frame of ``split`` whose reference raster holds the most ped_crossing and stop_line
    cells inside the covered IPM range."""
    from hgeo.data.dataset import OpenLaneDataset
    from hgeo.prior_score import reference_bev

    ds = OpenLaneDataset(root, split, cfg, with_images=False)
    rare = [k for k, c in enumerate(cfg.prior.classes) if c in ("ped_crossing", "stop_line")]
    counts = []
    for i, token in enumerate(ds.tokens):
        ref = reference_bev(root, token, cfg)
        counts.append(-1 if ref is None else int((ref[rare] & covered(ds.info(i), ds.cameras, cfg)).sum()))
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

    from hgeo.data.config import DataConfig
    from hgeo.data.dataset import OpenLaneDataset
    from hgeo.prior_score import iou_counts, panels_png, reference_bev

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
    mask = covered(meta, ds.cameras, base)

    def ious(layers: np.ndarray) -> list[str]:
        inter, union = iou_counts(layers > 0.5, ref, mask)
        return [f"IoU {i / u:.2f}" if u else "IoU -" for i, u in zip(inter, union)]

    rows = [("oracle", priors["gt"], ious(priors["gt"])), ("learned", priors["learned"], ious(priors["learned"])),
            ("raster", ref & mask, None)]
    panels_png(args.out, rows, mask, base.prior.classes, base,
               f"{'/'.join(token)}: oracle and learned prior against the BEV raster "
               f"(segmenter {args.segmenter.parent.name})")
    print(args.out)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

"""IPM accuracy: per-class IoU of the ``gt`` road-structure prior against the BEV raster.

    .venv/bin/python benchmarks/ipm_prior.py [--segments 2] [--frames 8] [--size 640x360]

For each preset (flat: ``crossroad`` and ``t_junction`` with ``grade = 0``; graded: ``straight``
and ``curve`` with their preset grades, ``crossroad`` forced to a 4 % grade) the script renders
``--segments`` x ``--frames`` frames with ``simdata generate`` at ``--size``, runs
``hgeo.prior_cli.compute`` with ``prior.source = "gt"`` (cells inside the IPM range that some
camera images), and prints per class the IoU summed over all frames plus the median and the
10th percentile of the per-frame IoU. ``-`` means the class never appeared.
"""

from __future__ import annotations

import argparse
import re
import statistics
import tempfile
from pathlib import Path

import numpy as np

from hgeo.data import DataConfig, OpenLaneDataset, PriorConfig
from hgeo.ipm import ipm_range_mask
from hgeo.prior_cli import frame_coverage, iou_counts, reference_bev
from simdata.generate import GenerateJob, generate

ROOT = Path(__file__).resolve().parents[1]
CASES = [  # (label, preset, grade override or None)
    ("crossroad flat", "crossroad", 0.0),
    ("t_junction flat", "t_junction", 0.0),
    ("straight graded (preset 0-4 %)", "straight", None),
    ("curve graded (preset 0-4 %)", "curve", None),
    ("crossroad 4 % grade", "crossroad", 0.04),
]


def _preset(tmp: Path, name: str, grade: float | None, size: tuple[int, int]) -> Path:
    text = (ROOT / "simdata" / "scenes" / f"{name}.toml").read_text()
    if "[render]" in text:
        text = re.sub(r"(?m)^enabled = false", "enabled = true", text)
        text = re.sub(r"(?m)^resolution_scale = .*$", "resolution_scale = 1.0", text)
    else:
        text += "\n[render]\nenabled = true\n"
    if grade is not None:
        text = re.sub(r"(?m)^grade = .*$", f"grade = {grade}", text)
        if "grade =" not in text:
            text = text.replace("[road]\n", f"[road]\ngrade = {grade}\n", 1)
    if re.search(r"(?m)^image_size = ", text):
        text = re.sub(r"(?m)^image_size = .*$", f"image_size = [{size[0]}, {size[1]}]", text)
    else:
        text += f"\n[rig]\nimage_size = [{size[0]}, {size[1]}]\n"
    path = tmp / f"{name}_{grade}.toml"
    path.write_text(text)
    return path


def score(root: Path, cfg: DataConfig) -> tuple[np.ndarray, np.ndarray, list[np.ndarray]]:
    """(intersection, union) per class summed over frames, and per-frame IoU arrays (NaN: absent)."""
    mask = ipm_range_mask(cfg).numpy()
    C = len(cfg.prior.classes)
    inter, union, per_frame = np.zeros(C), np.zeros(C), []
    ds = OpenLaneDataset(root, "train", cfg, with_images=False)
    for i, token in enumerate(ds.tokens):
        seen = mask & frame_coverage(ds, i, cfg)
        a, b = iou_counts(ds.compute_prior(i).numpy() > 0.5, reference_bev(root, token, cfg), seen)
        inter += a
        union += b
        per_frame.append(np.where(b > 0, a / np.maximum(b, 1), np.nan))
    return inter, union, per_frame


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--segments", type=int, default=2)
    ap.add_argument("--frames", type=int, default=8)
    ap.add_argument("--size", default="640x360", help="camera image size WxH")
    args = ap.parse_args()
    size = tuple(int(v) for v in args.size.split("x"))
    cfg = DataConfig(prior=PriorConfig(source="gt", cache=False))
    classes = cfg.prior.classes
    print(f"gt prior IoU, {args.segments} segments x {args.frames} frames per case, images {args.size}, "
          f"IPM range +-{cfg.ipm_range[0]:g} x +-{cfg.ipm_range[1]:g} m, cells {cfg.cell_size[0]:.3f} m")
    print(f"{'case':34s} " + " ".join(f"{c:>24s}" for c in classes))
    print(f"{'':34s} " + " ".join(f"{'total / median / p10':>24s}" for _ in classes))
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        for label, preset, grade in CASES:
            out = tmp / re.sub(r"\W+", "_", label)
            generate(GenerateJob(scene=str(_preset(tmp, preset, grade, size)), out=out, split="train",
                                 frames=args.frames, segments=args.segments, seed=7, render=True), progress=False)
            inter, union, per_frame = score(out, cfg)
            cols = []
            for k in range(len(classes)):
                vals = [f[k] for f in per_frame if not np.isnan(f[k])]
                if not union[k]:
                    cols.append(f"{'-':>24s}")
                    continue
                cols.append(f"{inter[k] / union[k]:.2f} / {statistics.median(vals):.2f} / "
                            f"{np.percentile(vals, 10):.2f}".rjust(24))
            print(f"{label:34s} " + " ".join(cols), flush=True)


if __name__ == "__main__":
    main()

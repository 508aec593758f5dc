"""IPM accuracy: per-class IoU of the ``gt`` road-structure prior against the BEV raster.

    .venv/bin/python benchmarks/ipm_prior.py [--segments 2] [--frames 8] [--size 640x360]

For each preset (flat: ``crossroad`` and ``t_junction`` with ``grade = 0``; graded: ``straight``
and ``curve`` with their preset grades, ``crossroad`` forced to a 4 % grade) the script renders
``--segments`` x ``--frames`` frames with ``simdata generate`` at ``--size``, runs
``hgeo.prior_score.compute`` with ``prior.source = "gt"`` (cells inside the IPM range that some
camera images), and prints per class the IoU summed over all frames, on the covered cells and on
the cells some camera actually sees (``iou_observed``: vehicles and poles in front removed).
``-`` means the class never appeared.
"""

from __future__ import annotations

import argparse
import re
import tempfile
from pathlib import Path

from hgeo.data import DataConfig, PriorConfig
from hgeo.prior_score import compute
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
    print(f"{'case':34s} " + " ".join(f"{c:>22s}" for c in classes))
    print(f"{'':34s} " + " ".join(f"{'covered / observed':>22s}" for _ in classes))
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        for label, preset, grade in CASES:
            out = tmp / re.sub(r"\W+", "_", label)
            generate(GenerateJob(scene=str(_preset(tmp, preset, grade, size)), out=out, split="train",
                                 frames=args.frames, segments=args.segments, seed=7, render=True), progress=False)
            res = compute(out, cfg, write_cache=False, log=lambda *_: None)
            fmt = lambda v: "-" if v is None else f"{v:.2f}"
            print(f"{label:34s} " + " ".join(f"{fmt(res['iou'][c]) + ' / ' + fmt(res['iou_observed'][c]):>22s}"
                                             for c in classes), flush=True)


if __name__ == "__main__":
    main()

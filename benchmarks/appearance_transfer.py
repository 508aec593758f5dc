"""Does appearance randomisation transfer? The perspective segmenter trained on the plain look and
on the randomised look, scored on a held-out look neither saw.

    .venv/bin/python benchmarks/appearance_transfer.py --out /tmp/transfer [--steps 1000 --seeds 0 1 2
        --segments 6 --frames 6 --val-segments 2 --width 256 --height 144 --workers 2]

1. Data (``simdata generate``, crossroads and T-junctions with crosswalks, ``--width x --height``,
   4 spp), four datasets of the same scene preset that differ only in ``[appearance] look``:
   ``plain`` and ``randomised`` train splits (``--segments``, seed 0: the same networks, drives
   and cameras, only the look differs), and ``heldout`` and ``plain_val`` val splits
   (``--val-segments``, seed 1: the same networks as each other, unseen in training). The
   held-out look (``scenes/looks/heldout.toml``) is dusk + a wet road + vivid car paints + thick
   haze + worn paint + a low-quality camera: outside every range of ``randomised``.
2. ``configs/segmenter.toml`` (image size and crop scaled to the renders) trained ``--steps``
   steps on each train split, once per ``--seeds`` entry (the segmenter's seed: init, crops,
   augmentation); same frame count, steps and schedule for both looks.
3. Per-class perspective IoU (``hgeo.segmenter.evaluate``) of every run on ``heldout`` and on
   ``plain_val``; per look the mean over seeds and a 95 % t interval (``mean +- t_{0.975, n-1}
   s / sqrt(n)``). Verdict: randomised beats plain on held-out for divider and road_boundary
   (mean above; "separated" when the intervals do not overlap).

Writes ``OUT/appearance_transfer.json`` and prints a Markdown table. The defaults took 25 min on
a busy 2-core CPU (docs/results.md, "Appearance transfer").
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SCENE = ROOT / "configs" / "segmenter_scene.toml"  # with the look, frame count and image size set per run
#: (dataset name, look, split, seed, segments argument)
DATASETS = (("plain", "plain", "train", 0, "segments"), ("randomised", "randomised", "train", 0, "segments"),
            ("heldout", "heldout", "val", 1, "val_segments"), ("plain_val", "plain", "val", 1, "val_segments"))
THIN = ("divider", "road_boundary")
#: two-sided 95 % Student t quantiles by degrees of freedom
T975 = {1: 12.706, 2: 4.303, 3: 3.182, 4: 2.776, 5: 2.571, 6: 2.447, 7: 2.365, 8: 2.306, 9: 2.262}


def generate(out: Path, args) -> dict[str, float]:
    from simdata.invoke import generate as simdata_generate

    secs = {}
    for name, look, split, seed, seg_key in DATASETS:
        sets = {"scene.name": f"transfer_{look}", "appearance.look": look, "frames.count": args.frames,
                "rig.image_size": [args.width, args.height]}
        t0 = time.perf_counter()
        simdata_generate(SCENE, out / name, split=split, segments=getattr(args, seg_key), seed=seed,
                         workers=args.workers, sets=sets)
        secs[name] = round(time.perf_counter() - t0, 1)
    return secs


def segmenter_config(args, seed: int):
    """``configs/segmenter.toml`` with the render size, a crop of half of it, ``--steps`` and ``seed``."""
    from hgeo.segmenter.config import SegmenterConfig

    crop = [args.width // 2 // 16 * 16, args.height // 2 // 16 * 16 + 16]
    return SegmenterConfig.load(ROOT / "configs" / "segmenter.toml",
                                {"model.image_size": [args.width, args.height], "train.crop": crop,
                                 "train.steps": args.steps, "train.seed": seed})


def interval(values: list[float]) -> dict:
    """Mean and 95 % t interval of ``values`` (None entries are dropped)."""
    v = [x for x in values if x is not None]
    if not v:
        return {"mean": None, "lo": None, "hi": None, "n": 0}
    m = sum(v) / len(v)
    if len(v) < 2:
        return {"mean": m, "lo": None, "hi": None, "n": 1}
    s = math.sqrt(sum((x - m) ** 2 for x in v) / (len(v) - 1))
    h = T975.get(len(v) - 1, 1.96) * s / math.sqrt(len(v))
    return {"mean": m, "lo": m - h, "hi": m + h, "n": len(v)}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--steps", type=int, default=1000, help="segmenter steps per run (400 left the thin classes unlearnt)")
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    ap.add_argument("--segments", type=int, default=6, help="train segments per look")
    ap.add_argument("--val-segments", type=int, default=2)
    ap.add_argument("--frames", type=int, default=6)
    ap.add_argument("--width", type=int, default=256)
    ap.add_argument("--height", type=int, default=144)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--skip-generate", action="store_true", help="reuse OUT's datasets")
    args = ap.parse_args(argv)

    from hgeo.segmenter.evaluate import evaluate
    from hgeo.segmenter.train import train

    args.out.mkdir(parents=True, exist_ok=True)
    t_start = time.perf_counter()
    report: dict = {"args": {k: (str(v) if isinstance(v, Path) else v) for k, v in vars(args).items()}}
    if not args.skip_generate:
        report["generate_seconds"] = generate(args.out, args)
        print(f"generated {report['generate_seconds']}", flush=True)
    runs = []
    for look in ("plain", "randomised"):
        for seed in args.seeds:
            cfg = segmenter_config(args, seed)
            run_dir = args.out / f"seg_{look}_{seed}"
            summary = train(cfg, args.out / look, run_dir, log=lambda *_: None)
            ckpt = run_dir / "last.pt"
            scores = {name: evaluate(ckpt, args.out / name, "val", png=args.out / f"eval_{look}_{seed}_{name}.png")
                      for name in ("heldout", "plain_val")}
            runs.append({"look": look, "seed": seed, "train_seconds": summary.get("seconds"),
                         "train_images": summary.get("images"),
                         **{name: {"iou": s["iou"], "miou": s["miou"], "images": s["images"]}
                            for name, s in scores.items()}})
            print(f"{look:10s} seed {seed}: train {summary.get('seconds')} s; held-out "
                  + ", ".join(f"{c} {v:.3f}" for c, v in scores["heldout"]["iou"].items() if v is not None), flush=True)
    classes = list(runs[0]["heldout"]["iou"])
    table = {}
    for name in ("heldout", "plain_val"):
        table[name] = {look: {c: interval([r[name]["iou"][c] for r in runs if r["look"] == look]) for c in classes}
                       for look in ("plain", "randomised")}
        for look in ("plain", "randomised"):
            table[name][look]["miou"] = interval([r[name]["miou"] for r in runs if r["look"] == look])
    verdict = {}
    for c in THIN:
        p, r = table["heldout"]["plain"][c], table["heldout"]["randomised"][c]
        better = p["mean"] is not None and r["mean"] is not None and r["mean"] > p["mean"]
        separated = better and p["hi"] is not None and r["lo"] is not None and r["lo"] > p["hi"]
        verdict[c] = {"randomised_better": better, "intervals_separated": separated,
                      "gain": None if not (p["mean"] is not None and r["mean"] is not None) else r["mean"] - p["mean"]}
    report.update(runs=runs, table=table, verdict=verdict,
                  goal_met=all(v["randomised_better"] for v in verdict.values()),
                  total_seconds=round(time.perf_counter() - t_start, 1))

    def cell(s):
        if s["mean"] is None:
            return "-"
        return f"{s['mean']:.3f}" + (f" [{s['lo']:.3f}, {s['hi']:.3f}]" if s["lo"] is not None else "")

    lines = [f"| trained on | scored on | {' | '.join(classes)} | mIoU |", "|---" * (len(classes) + 3) + "|"]
    for name in ("heldout", "plain_val"):
        for look in ("plain", "randomised"):
            row = table[name][look]
            lines.append(f"| {look} | {name} | " + " | ".join(cell(row[c]) for c in classes) + f" | {cell(row['miou'])} |")
    print("\n".join(lines))
    for c, v in verdict.items():
        print(f"{c}: randomised {'beats' if v['randomised_better'] else 'does NOT beat'} plain on held-out "
              f"(gain {v['gain']:+.3f}{', intervals separated' if v['intervals_separated'] else ''})"
              if v["gain"] is not None else f"{c}: no score")
    print(f"total {report['total_seconds']} s")
    report["markdown"] = "\n".join(lines)
    from hgeo.dataformat import atomic_write_json
    atomic_write_json(args.out / "appearance_transfer.json", report, indent=1, allow_nan=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())

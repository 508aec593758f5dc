"""Does appearance randomisation transfer? The perspective segmenter trained on the plain look and
on the randomised look, scored on a held-out look neither saw, at one or more training budgets.

    .venv/bin/python benchmarks/appearance_transfer.py --out /tmp/transfer [--steps 1000 3000
        --seeds 0 1 2 --segments 6 --frames 6 --val-segments 2 --width 256 --height 144 --workers 2]

1. Data (``simdata generate``, crossroads and T-junctions with crosswalks, ``--width x --height``,
   4 spp), four datasets of the same scene preset that differ only in ``[appearance] look``:
   ``plain`` and ``randomised`` train splits (``--segments``, seed 0: the same networks, drives
   and cameras, only the look differs), and ``heldout`` and ``plain_val`` val splits
   (``--val-segments``, seed 1: the same networks as each other, unseen in training). The
   held-out look (``scenes/looks/heldout.toml``) is dusk + a wet road + vivid car paints + thick
   haze + worn paint + a low-quality camera: outside every range of ``randomised``.
2. ``configs/segmenter.toml`` (image size and crop scaled to the renders) trained on each train
   split once per ``--seeds`` entry (the segmenter's seed: init, crops, augmentation) and per
   ``--steps`` budget (each budget its own cosine schedule); the same frames, steps and schedule
   for both looks, so both get the same compute, and the train seconds are reported beside it.
3. Per-class perspective IoU (``hgeo.segmenter.evaluate``) of every run on ``heldout`` and on
   ``plain_val``; per look and budget the mean over seeds and a 95 % t interval (``mean +-
   t_{0.975, n-1} s / sqrt(n)``). Verdict at the largest budget: randomised beats plain on held-out
   for divider and road_boundary (mean above; "separated" when the intervals do not overlap); and
   per look the held-out mIoU gained from the second-largest budget to the largest (a curve that
   has flattened gains little).

4. ``--leave-out FACTOR ...`` (when randomisation loses): for each factor group of ``FACTORS``, a
   train split in the randomised look with that group set to its neutral value (the same networks
   and seed), trained at ``--leave-out-steps`` (default: the largest budget) with the same seeds.
   Per factor the paired difference to the full randomised look on held-out (mean over seeds and
   a 95 % t interval): a factor whose removal raises the held-out score is one that hurts.

Every run writes ``OUT/seg_{look}_{seed}_{steps}/scores.json`` when it is scored, and a run whose
file exists is not trained again: an interrupted benchmark resumes, and processes with disjoint
``--seeds`` (and ``--skip-generate``) can share the 2 cores; a last call over all seeds gathers
them. Writes ``OUT/appearance_transfer.json``, the curve ``OUT/appearance_transfer.png`` and prints
a Markdown table per budget. docs/results.md, "Appearance transfer", has the measured figures.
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
LOOKS = ("plain", "randomised")
#: factor group of the randomised look -> the ``[appearance]`` values that switch it off (the neutral
#: defaults of ``simdata.config.AppearanceConfig``); the rest of scenes/looks/randomised.toml stays
FACTORS = {
    "sky": {"appearance.overcast": 0.0, "appearance.hour": [9.0, 16.0]},
    "haze": {"appearance.haze": [0.0, 0.0]},
    "asphalt": {"appearance.asphalt_texture": [0.0, 0.0]},
    "paint": {"appearance.paint_wear": [0.0, 0.0], "appearance.dash_missing": [0.0, 0.0]},
    "vehicles": {"appearance.vehicle_classes": {"car": 1.0}, "appearance.parked_cars": [0.0, 0.0]},
    "camera": {"appearance.exposure": [0.0, 0.0], "appearance.white_balance": [0.0, 0.0],
               "appearance.vignetting": [0.0, 0.0], "appearance.noise": [0.0, 0.0],
               "appearance.jpeg_quality": [90, 90]},
}


def datasets(leave_out) -> list[tuple[str, str, str, int, str, dict]]:
    """(name, look, split, seed, segments argument, extra scene values) of every dataset of a run."""
    out = [(*d, {}) for d in DATASETS]
    out += [(f"randomised_no_{f}", "randomised", "train", 0, "segments", FACTORS[f]) for f in leave_out]
    return out


def generate(out: Path, args) -> dict[str, float]:
    """Generate every dataset; with ``--skip-generate`` only those without a ``manifest.json``."""
    from simdata.invoke import generate as simdata_generate

    secs = {}
    for name, look, split, seed, seg_key, extra in datasets(args.leave_out):
        if args.skip_generate and (out / name / "manifest.json").is_file():
            continue
        sets = {"scene.name": f"transfer_{name}", "appearance.look": look, "frames.count": args.frames,
                "rig.image_size": [args.width, args.height], **extra}
        t0 = time.perf_counter()
        simdata_generate(SCENE, out / name, split=split, segments=getattr(args, seg_key), seed=seed,
                         workers=args.workers, sets=sets)
        secs[name] = round(time.perf_counter() - t0, 1)
    return secs


def segmenter_config(args, seed: int, steps: int):
    """``configs/segmenter.toml`` with the render size, a crop of half of it, ``steps`` and ``seed``."""
    from hgeo.segmenter.config import SegmenterConfig

    crop = [args.width // 2 // 16 * 16, args.height // 2 // 16 * 16 + 16]
    return SegmenterConfig.load(ROOT / "configs" / "segmenter.toml",
                                {"model.image_size": [args.width, args.height], "train.crop": crop,
                                 "train.steps": steps, "train.seed": seed})


def interval(values: list[float]) -> dict:
    """Mean and 95 % t interval of ``values`` (``hgeo.experiment.stats.t_interval``; None entries are
    dropped, and an undefined mean or end is None)."""
    from hgeo.experiment.stats import t_interval

    t = t_interval([x for x in values if x is not None])
    def end(x):
        return None if math.isnan(x) else x
    return {"mean": end(t.mean), "lo": end(t.low), "hi": end(t.high), "n": t.n}


def run_one(args, look: str, seed: int, steps: int) -> dict:
    """Train one segmenter and score it on both val splits; cached in the run's ``scores.json``."""
    import json

    from hgeo.dataformat import atomic_write_json
    from hgeo.segmenter.evaluate import evaluate
    from hgeo.segmenter.train import train

    run_dir = args.out / f"seg_{look}_{seed}_{steps}"
    cached = run_dir / "scores.json"
    if cached.is_file():
        return json.loads(cached.read_text())
    summary = train(segmenter_config(args, seed, steps), args.out / look, run_dir, log=lambda *_: None)
    scores = {name: evaluate(run_dir / "last.pt", args.out / name, "val",
                             png=args.out / f"eval_{look}_{seed}_{steps}_{name}.png")
              for name in ("heldout", "plain_val")}
    run = {"look": look, "seed": seed, "steps": steps, "train_seconds": summary.get("seconds"),
           "train_cpu_seconds": summary.get("cpu_seconds"),
           "train_images": summary.get("images"),
           **{name: {"iou": s["iou"], "miou": s["miou"], "images": s["images"]} for name, s in scores.items()}}
    atomic_write_json(cached, run, indent=1, allow_nan=True)
    return run


def summarise(runs: list[dict], steps: int, looks) -> dict:
    """Per val split and look: ``{class | "miou" | "train_seconds": interval}`` over the seeds at ``steps``."""
    at = [r for r in runs if r["steps"] == steps]
    classes = list(runs[0]["heldout"]["iou"])
    table = {}
    for name in ("heldout", "plain_val"):
        table[name] = {look: {c: interval([r[name]["iou"][c] for r in at if r["look"] == look]) for c in classes}
                       for look in looks}
        for look in looks:
            table[name][look]["miou"] = interval([r[name]["miou"] for r in at if r["look"] == look])
            table[name][look]["train_seconds"] = interval([r["train_seconds"] for r in at if r["look"] == look])
    return table


def leave_one_out(runs: list[dict], steps: int, factors) -> dict:
    """Per factor: held-out ``{class | "miou": paired interval}`` of leaving it out minus the full
    randomised look, over the seeds both have at ``steps``."""
    def at(look):
        return {r["seed"]: r["heldout"] for r in runs if r["look"] == look and r["steps"] == steps}

    full = at("randomised")
    out = {}
    for f in factors:
        loo = at(f"randomised_no_{f}")
        seeds = sorted(set(full) & set(loo))
        cells = {c: interval([loo[s]["iou"][c] - full[s]["iou"][c] for s in seeds
                              if loo[s]["iou"][c] is not None and full[s]["iou"][c] is not None])
                 for c in (*THIN, "ped_crossing")}
        cells["miou"] = interval([loo[s]["miou"] - full[s]["miou"] for s in seeds])
        out[f] = cells
    return out


def draw_curve(path: Path, tables: dict[int, dict]) -> None:
    """Held-out (solid) and plain_val (dashed) IoU against the budget, per look, for the thin classes and mIoU."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from simdata.files import atomic_write_figure

    budgets = sorted(tables)
    panels = (*THIN, "ped_crossing", "miou")
    fig, axes = plt.subplots(1, len(panels), figsize=(4 * len(panels), 3.4), sharex=True)
    for ax, c in zip(axes, panels):
        for look, colour in zip(LOOKS, ("tab:blue", "tab:orange")):
            for name, style in (("heldout", "-"), ("plain_val", "--")):
                cells = [tables[b][name][look][c] for b in budgets]
                xs = [b for b, s in zip(budgets, cells) if s["mean"] is not None]
                ms = [s["mean"] for s in cells if s["mean"] is not None]
                err = [[s["mean"] - s["lo"] if s["lo"] is not None else 0 for s in cells if s["mean"] is not None],
                       [s["hi"] - s["mean"] if s["hi"] is not None else 0 for s in cells if s["mean"] is not None]]
                ax.errorbar(xs, ms, yerr=err, fmt=style + "o", color=colour, capsize=3, ms=4,
                            label=f"{look} on {name}")
        ax.set_title(c if c != "miou" else "mIoU")
        ax.set_xlabel("training steps (batch 8)")
        ax.set_ylim(0, 1)
        ax.grid(alpha=0.3)
    axes[0].set_ylabel("IoU (mean, 95 % t interval)")
    axes[0].legend(fontsize=7)
    fig.tight_layout()
    atomic_write_figure(path, fig, dpi=110)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--steps", type=int, nargs="+", default=[1000],
                    help="segmenter steps per run, one budget or several (400 left the thin classes unlearnt)")
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    ap.add_argument("--segments", type=int, default=6, help="train segments per look")
    ap.add_argument("--val-segments", type=int, default=2)
    ap.add_argument("--frames", type=int, default=6)
    ap.add_argument("--width", type=int, default=256)
    ap.add_argument("--height", type=int, default=144)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--skip-generate", action="store_true",
                    help="reuse OUT's datasets (generate only those without a manifest.json)")
    ap.add_argument("--leave-out", nargs="*", default=[], choices=sorted(FACTORS),
                    help="factor groups of the randomised look to leave out one at a time")
    ap.add_argument("--leave-out-steps", type=int, default=None, help="budget of the leave-one-out runs")
    args = ap.parse_args(argv)

    from tqdm import tqdm

    args.out.mkdir(parents=True, exist_ok=True)
    t_start = time.perf_counter()
    report: dict = {"args": {k: (str(v) if isinstance(v, Path) else v) for k, v in vars(args).items()}}
    report["generate_seconds"] = generate(args.out, args)
    if report["generate_seconds"]:
        print(f"generated {report['generate_seconds']}", flush=True)
    budgets = sorted(set(args.steps))
    loo_steps = args.leave_out_steps or budgets[-1]
    loo_looks = [f"randomised_no_{f}" for f in args.leave_out]
    plan = [(look, seed, steps) for steps in budgets for look in LOOKS for seed in args.seeds]
    plan += [(look, seed, loo_steps) for look in loo_looks for seed in args.seeds]
    if args.leave_out and loo_steps not in budgets:
        plan += [("randomised", seed, loo_steps) for seed in args.seeds]
    runs = []
    for look, seed, steps in tqdm(plan, desc="segmenters", unit="run"):
        run = run_one(args, look, seed, steps)
        runs.append(run)
        tqdm.write(f"{look:10s} seed {seed} {steps:5d} steps: train {run['train_seconds']} s; held-out "
                   + ", ".join(f"{c} {v:.3f}" for c, v in run["heldout"]["iou"].items() if v is not None))
    tables = {steps: summarise(runs, steps, LOOKS) for steps in budgets}
    classes = list(runs[0]["heldout"]["iou"])
    last = tables[budgets[-1]]
    verdict = {}
    for c in THIN:
        p, r = last["heldout"]["plain"][c], last["heldout"]["randomised"][c]
        better = p["mean"] is not None and r["mean"] is not None and r["mean"] > p["mean"]
        separated = better and p["hi"] is not None and r["lo"] is not None and r["lo"] > p["hi"]
        verdict[c] = {"randomised_better": better, "intervals_separated": separated,
                      "gain": None if not (p["mean"] is not None and r["mean"] is not None) else r["mean"] - p["mean"]}
    flattening = {}
    if len(budgets) > 1:
        for look in LOOKS:
            a, b = (tables[s]["heldout"][look]["miou"]["mean"] for s in budgets[-2:])
            flattening[look] = {"from": budgets[-2], "to": budgets[-1], "heldout_miou_gain": b - a}
    loo = leave_one_out(runs, loo_steps, args.leave_out) if args.leave_out else {}
    loo_table = summarise(runs, loo_steps, ["randomised", *loo_looks]) if args.leave_out else {}
    report.update(runs=runs, tables={str(k): v for k, v in tables.items()}, verdict=verdict,
                  flattening=flattening, leave_one_out={"steps": loo_steps, "difference": loo, "table": loo_table},
                  goal_met=all(v["randomised_better"] for v in verdict.values()),
                  total_seconds=round(time.perf_counter() - t_start, 1))

    def cell(s):
        if s["mean"] is None:
            return "-"
        return f"{s['mean']:.3f}" + (f" [{s['lo']:.3f}, {s['hi']:.3f}]" if s["lo"] is not None else "")

    lines = [f"| steps | trained on | scored on | {' | '.join(classes)} | mIoU | train s |", "|---" * (len(classes) + 5) + "|"]
    for steps in budgets:
        for name in ("heldout", "plain_val"):
            for look in LOOKS:
                row = tables[steps][name][look]
                lines.append(f"| {steps} | {look} | {name} | " + " | ".join(cell(row[c]) for c in classes)
                             + f" | {cell(row['miou'])} | {row['train_seconds']['mean']:.0f} |")
    print("\n".join(lines))
    for c, v in verdict.items():
        print(f"{c} at {budgets[-1]} steps: randomised {'beats' if v['randomised_better'] else 'does NOT beat'} "
              f"plain on held-out (gain {v['gain']:+.3f}{', intervals separated' if v['intervals_separated'] else ''})"
              if v["gain"] is not None else f"{c}: no score")
    for look, f in flattening.items():
        print(f"{look}: held-out mIoU {f['heldout_miou_gain']:+.3f} from {f['from']} to {f['to']} steps")
    if loo:
        cols = (*THIN, "ped_crossing", "miou")
        loo_lines = ["| randomised look | " + " | ".join(cols) + " | " + " | ".join(f"Δ {c}" for c in cols) + " |",
                     "|---" * (1 + 2 * len(cols)) + "|",
                     "| full | " + " | ".join(cell(loo_table["heldout"]["randomised"][c]) for c in cols) + " | "
                     + " | ".join("(reference)" for _ in cols) + " |"]
        for f in args.leave_out:
            row = loo_table["heldout"][f"randomised_no_{f}"]
            loo_lines.append(f"| without {f} | " + " | ".join(cell(row[c]) for c in cols) + " | "
                             + " | ".join(cell(loo[f][c]) for c in cols) + " |")
        print("\n".join(loo_lines))
        lines += ["", (f"Leave one out at {loo_steps} steps: held-out IoU, then the paired difference to the full "
                       "randomised look (positive: the factor hurts)"), "", *loo_lines]
    print(f"total {report['total_seconds']} s")
    report["markdown"] = "\n".join(lines)
    from hgeo.dataformat import atomic_write_json
    atomic_write_json(args.out / "appearance_transfer.json", report, indent=1, allow_nan=True)
    draw_curve(args.out / "appearance_transfer.png", tables)
    return 0


if __name__ == "__main__":
    sys.exit(main())

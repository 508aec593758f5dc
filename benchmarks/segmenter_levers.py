"""The segmenter's thin-class levers, one at a time against the baseline, at the same step count.

    python benchmarks/segmenter_levers.py --data DATA --out OUT [--cover-data DATA2] [--steps N] [--seed S]
        [--levers baseline dice lovasz rare cover] [--bev] [--set model.channels=[16,32,64,128] ...]

``DATA`` is a rendered dataset with train and val splits (``benchmarks/segmenter.py``'s:
``configs/segmenter_scene.toml``, 8 train segments x 8 frames seed 0, 2 val x 8 seed 1);
``DATA2`` the same segments rendered with coverage-aware labels (``--set
render.label_supersample=4``: the same RGB, other labels). The baseline is ``configs/segmenter.toml``
with its thin-class terms off (the cross-entropy alone: ``train.dice_weight``, ``lovasz_weight`` and
``rare_fraction`` 0), and every lever is that baseline with one change:

* ``baseline``: as it is;
* ``dice``: ``train.dice_weight = 1``;
* ``lovasz``: ``train.lovasz_weight = 1``;
* ``rare``: ``train.rare_fraction = 0.25`` (stop_line);
* ``cover``: trained on ``DATA2``'s labels;
* levers joined with ``+`` (``dice+rare+cover``): all of their changes at once (``dice+lovasz+rare``
  is the shipped ``configs/segmenter.toml``).

Each is trained (``hgeo.segmenter.train``) into ``OUT/<lever>`` and scored on ``DATA``'s val split
(exact pixel-centre labels; with ``--cover-data`` also on ``DATA2``'s coverage-aware val labels) with
``hgeo.segmenter.evaluate``. A lever already trained in ``OUT`` is scored again, not retrained.
With ``--bev`` each lever's learned prior is also scored in BEV against the oracle's on ``DATA``'s
val frames (``hgeo.prior_score.learned_against_oracle``: covered cells, and cells some camera
sees; the oracle is computed once, into ``OUT/oracle_bev.json``), and a second table gives the
learned BEV IoU per class and its fraction of the oracle's (over observed cells: the fraction
alone). Prints one line per lever (perspective IoU per class, train seconds) and writes
``OUT/levers.json``. One seed per run (``--seed``): a direction, not a verdict.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
#: the thin-class terms of the baseline: the cross-entropy alone
BASELINE = {"dice_weight": 0.0, "lovasz_weight": 0.0, "rare_fraction": 0.0}
LEVERS = {"baseline": {}, "dice": {"dice_weight": 1.0}, "lovasz": {"lovasz_weight": 1.0},
          "rare": {"rare_fraction": 0.25}, "cover": {}}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--data", type=Path, required=True, help="rendered dataset with train and val")
    ap.add_argument("--cover-data", type=Path, help="the same segments with coverage-aware labels (lever cover)")
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--steps", type=int, help="override train.steps (the same for every lever)")
    ap.add_argument("--seed", type=int, help="override train.seed (the same for every lever; one OUT per seed)")
    ap.add_argument("--levers", nargs="+", default=list(LEVERS),
                    help=f"levers to run, of {', '.join(LEVERS)}, or several joined with + (default: each alone)")
    ap.add_argument("--bev", action="store_true", help="also score each lever's prior in BEV against the oracle")
    ap.add_argument("--set", dest="sets", action="append", default=[], metavar="KEY=VALUE",
                    help="override a key of configs/segmenter.toml for every lever (repeatable)")
    args = ap.parse_args(argv)
    for lever in args.levers:
        if any(part not in LEVERS for part in lever.split("+")):
            ap.error(f"--levers {lever}: expected names of {', '.join(LEVERS)} joined with +")
    if any("cover" in lever.split("+") for lever in args.levers) and args.cover_data is None:
        ap.error("--levers cover needs --cover-data")

    from hgeo.dataformat import atomic_write_json
    from hgeo.prior_score import learned_against_oracle
    from hgeo.segmenter.config import SEG_CLASSES, SegmenterConfig
    from hgeo.segmenter.evaluate import evaluate
    from hgeo.segmenter.train import train
    from simdata.tomlconfig import parse_assignments

    base = SegmenterConfig.load(ROOT / "configs" / "segmenter.toml", parse_assignments(args.sets))
    if args.steps:
        base = base.replace_train(steps=args.steps)
    if args.seed is not None:
        base = base.replace_train(seed=args.seed)
    path = args.out / "levers.json"
    report = json.loads(path.read_text()) if path.exists() else {}
    oracle_path = args.out / "oracle_bev.json"
    oracle = json.loads(oracle_path.read_text()) if args.bev and oracle_path.exists() else None
    for lever in args.levers:
        parts = lever.split("+")
        changes = {**BASELINE, **{k: v for part in parts for k, v in LEVERS[part].items()}}
        cfg = dataclasses.replace(base, train=dataclasses.replace(base.train, **changes))
        data = args.cover_data if "cover" in parts else args.data
        run = args.out / lever
        if not (run / "last.pt").exists():
            train(cfg, data, run, log=lambda *_: None)
        summary = json.loads((run / "train.json").read_text())
        row = {"steps": summary["steps"], "train_seconds": summary["seconds"],
               "val_exact": evaluate(run / "last.pt", args.data, "val", png=run / "seg_eval.png")}
        if args.cover_data is not None:
            row["val_cover"] = evaluate(run / "last.pt", args.cover_data, "val")
        if args.bev:
            row["bev"] = learned_against_oracle(args.data, run / "last.pt", ["val"], oracle=oracle)
            if oracle is None:
                oracle = row["bev"]["oracle"]
                atomic_write_json(oracle_path, oracle, indent=1, allow_nan=True)
            row["bev"].pop("oracle")
        report[lever] = row
        atomic_write_json(path, report, indent=1, allow_nan=True)

    fmt = lambda v: "  -  " if v is None else f"{v:.3f}"
    width = max(9, *(len(k) for k in report))
    print(f"{'lever':{width}s} {'labels':6s} " + " ".join(f"{c[:13]:>13s}" for c in SEG_CLASSES) + "   steps  train s")
    for lever, row in report.items():
        for key in ("val_exact", "val_cover"):
            if key in row:
                print(f"{lever:{width}s} {key[4:]:6s} " + " ".join(f"{fmt(row[key]['iou'][c]):>13s}" for c in SEG_CLASSES)
                      + f"   {row['steps']:5d}  {row['train_seconds']:7.0f}")
    if oracle is not None:
        classes = oracle["classes"]
        print(f"\nBEV IoU on {oracle['scored_frames']} val frames. Covered cells: IoU (fraction of the oracle's) | "
              "observed cells: the oracle's IoU, then each lever's fraction of it")
        print(f"{'':{width}s} " + " ".join(f"{c[:13]:>17s}" for c in classes) + " | "
              + " ".join(f"{c[:7]:>7s}" for c in classes))
        print(f"{'oracle':{width}s} " + " ".join(f"{fmt(oracle['iou'][c]):>17s}" for c in classes) + " | "
              + " ".join(f"{fmt((oracle['iou_observed'] or {}).get(c)):>7s}" for c in classes))
        for lever, row in report.items():
            if "bev" not in row:
                continue
            b = row["bev"]
            cells = [f"{fmt(b['learned']['iou'][c])} ({fmt(b['ratio'][c])})" for c in classes]
            print(f"{lever:{width}s} " + " ".join(f"{cell:>17s}" for cell in cells) + " | "
                  + " ".join(f"{fmt((b['ratio_observed'] or {}).get(c)):>7s}" for c in classes))
    return 0


if __name__ == "__main__":
    sys.exit(main())

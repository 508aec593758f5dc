"""The learned prior against the oracle: train the segmenter, score it in perspective and in BEV.

    python benchmarks/segmenter.py --out /tmp/segbench [--data DIR] [--ckpt SEG/last.pt] [--steps N]

1. Data (unless ``--data``): ``configs/segmenter_scene.toml`` (crossroads and T-junctions with crosswalks, 320x180,
   4 spp): 8 train segments (seed 0) and 2 held-out val segments (seed 1) of 8 frames, into
   ``OUT/data``; the generation time is reported.
2. The segmenter (unless ``--ckpt``): ``configs/segmenter.toml`` trained on the train split into
   ``OUT/seg``; train time from its ``train.json``.
3. Perspective IoU per class on val (``hgeo.segmenter.evaluate``), with ms per camera image.
4. BEV IoU on the same val frames (``hgeo.prior_score.learned_against_oracle``, ``hgeo prior``'s scoring:
   covered cells, and cells some camera actually sees), for ``source = gt`` (the oracle: maps
   from the rendered labels) and ``source = learned``; ms per frame of each prior (6 cameras, IPM
   included). The goal is a learned divider and road-boundary BEV IoU of at least 80 % of the
   oracle's. Results go to stdout and ``OUT/segmenter_bench.json``.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SCENE = ROOT / "configs" / "segmenter_scene.toml"
GOAL = 0.8  # learned / oracle BEV IoU for divider and road_boundary


def generate(out: Path) -> tuple[Path, float]:
    from simdata.invoke import generate as simdata_generate

    data = out / "data"
    t0 = time.perf_counter()
    for split, segments, seed in (("train", 8, 0), ("val", 2, 1)):
        simdata_generate(SCENE, data, split=split, segments=segments, seed=seed)
    return data, time.perf_counter() - t0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--data", type=Path, help="a rendered dataset with train and val (default: generate one)")
    ap.add_argument("--ckpt", type=Path, help="a trained segmenter (default: train one)")
    ap.add_argument("--steps", type=int, help="override train.steps")
    args = ap.parse_args(argv)

    from hgeo.prior_score import learned_against_oracle
    from hgeo.segmenter.config import SegmenterConfig
    from hgeo.segmenter.evaluate import evaluate
    from hgeo.segmenter.train import train

    report: dict = {}
    data = args.data
    if data is None:
        data, secs = generate(args.out)
        report["generate_seconds"] = round(secs, 1)
    ckpt = args.ckpt
    if ckpt is None:
        cfg = SegmenterConfig.load(ROOT / "configs" / "segmenter.toml")
        if args.steps:
            cfg = cfg.replace_train(steps=args.steps)
        train(cfg, data, args.out / "seg")
        ckpt = args.out / "seg" / "last.pt"
    summary = ckpt.parent / "train.json"
    if summary.exists():
        report["train"] = json.loads(summary.read_text())
    persp = evaluate(ckpt, data, "val", png=args.out / "seg_eval.png")
    report["perspective"] = persp
    report["bev"] = learned_against_oracle(data, ckpt, ["val"])
    oracle, learned, ratio = report["bev"]["oracle"], report["bev"]["learned"], report["bev"]["ratio"]
    oracle_ms, learned_ms = report["bev"]["oracle_ms_per_frame"], report["bev"]["learned_ms_per_frame"]
    report["goal_met"] = all((ratio[c] or 0) >= GOAL for c in ("divider", "road_boundary"))

    fmt = lambda v: "   -" if v is None else f"{v:.3f}"
    t = report.get("train", {})
    print(f"segmenter {ckpt}: {t.get('steps', '?')} steps on {t.get('images', '?')} images in "
          f"{t.get('seconds', '?')} s; {persp['ms_per_image']:.1f} ms per camera image")
    print(f"perspective IoU (val, {persp['images']} images): "
          + ", ".join(f"{c} {fmt(v)}" for c, v in persp["iou"].items()))
    print(f"BEV IoU (val, {oracle['frames']} frames)   oracle   learned  ratio   | observed: oracle  learned")
    for c in oracle["classes"]:
        obs_o = (oracle["iou_observed"] or {}).get(c)
        obs_l = (learned["iou_observed"] or {}).get(c)
        print(f"  {c:14s}               {fmt(oracle['iou'][c])}    {fmt(learned['iou'][c])}   "
              f"{fmt(ratio[c])}   |           {fmt(obs_o)}    {fmt(obs_l)}")
    print(f"prior ms/frame: oracle {oracle_ms:.0f}, learned {learned_ms:.0f}; "
          f"goal (divider, road_boundary >= {GOAL:.0%} of the oracle) {'met' if report['goal_met'] else 'not met'}")
    from hgeo.dataformat import atomic_write_json
    atomic_write_json(args.out / "segmenter_bench.json", report, indent=1, allow_nan=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())

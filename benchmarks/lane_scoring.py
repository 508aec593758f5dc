"""Where a lane model's scoring loss lies: duplicates (lane NMS) or false positives ranked high.

    .venv/bin/python benchmarks/lane_scoring.py --ckpt RUN/last.pt --data DATA [--split val]
        [--radii 1 1.5 2 3] [--out OUT.json]

`hgeo diagnose` reports DET_l with oracle confidences (1 for the predictions a one-to-one
assignment puts within 3 m of a GT lane, 0 for the rest); the gap to the real DET_l is the loss
from scoring. This splits it, on the checkpoint's predictions for DATA's split:

* **lane NMS**: in each frame, in order of confidence, a prediction within R metres (discrete
  Fréchet) of a higher-ranked kept one has its confidence set to 0 (it stays, ranked last). If
  duplicates were the loss, this would recover it;
* **false positives zeroed**: the model's own confidences, with every prediction the oracle
  calls a false positive set to 0 (the model's order among the true ones is kept);
* **ranked by distance**: every prediction ranked by its distance to the nearest GT lane;
* confidence bins: how many predictions of each confidence lie within 1, 2 and 3 m of a GT lane.

None is an official metric and none is a switch of the model: the benchmark says where a better
score head would gain, not how to build one.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from hgeo import diagnostics as dg
from hgeo.metrics.distances import pairwise_frechet
from hgeo.train.evaluate import evaluate, gt_collection
from simdata.files import atomic_write_json

BINS = ((0.0, 0.1), (0.1, 0.2), (0.2, 0.3), (0.3, 0.5), (0.5, 1.01))


def nms_confidences(preds: list, conf: np.ndarray, radius: float) -> np.ndarray:
    """Confidences after lane NMS: a prediction within `radius` metres (discrete Fréchet) of a
    higher-confidence kept prediction gets 0.

    Args:
        preds: P polylines (n, 3), metres.
        conf: (P,) confidences.
        radius: metres.

    Returns:
        (P,) float64.
    """
    conf = np.asarray(conf, np.float64)
    if len(preds) < 2:
        return conf.copy()
    d = pairwise_frechet(preds, preds)
    out, kept = conf.copy(), []
    for i in np.argsort(-conf, kind="stable"):
        if kept and d[i, kept].min() < radius:
            out[i] = 0.0
        else:
            kept.append(i)
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--ckpt", type=Path, required=True)
    ap.add_argument("--data", type=Path, required=True)
    ap.add_argument("--split", default="val")
    ap.add_argument("--radii", type=float, nargs="+", default=[1.0, 1.5, 2.0, 3.0])
    ap.add_argument("--out", type=Path)
    args = ap.parse_args(argv)

    gt = gt_collection(args.data, args.split)
    sub_path = (args.out.parent / f"{args.out.stem}_eval" if args.out else args.ckpt.parent / f"scoring_{args.split}")
    scores = evaluate(args.ckpt, args.data, split=args.split, out=sub_path.with_suffix(".json"), progress=False)
    frames = dg.lane_frames(gt, sub_path.with_suffix(".pkl"), args.split)
    matrices = dg.lane_matrices(frames)
    conf = [np.asarray(f["conf"], np.float64) for f in frames]
    oracle = [dg.oracle_confidences(f["frechet"]) for f in frames]
    nearest = [f["frechet"].min(0) if f["frechet"].size else np.full(len(c), np.inf) for f, c in zip(frames, conf)]
    report = {
        "ckpt": str(args.ckpt), "split": args.split, "frames": len(frames), "DET_l_official": scores["DET_l"],
        "DET_l": dg.det_l(matrices, conf),
        "DET_l_oracle_scores": dg.det_l(matrices, oracle),
        "DET_l_false_positives_zeroed": dg.det_l(matrices, [c * (o > 0) for c, o in zip(conf, oracle)]),
        "DET_l_ranked_by_distance": dg.det_l(matrices, [-d for d in nearest]),
        "DET_l_nms": {f"{r:g}": dg.det_l(matrices, [nms_confidences(f["preds"], c, r) for f, c in zip(frames, conf)])
                      for r in args.radii},
    }
    allc, alld = np.concatenate(conf), np.concatenate(nearest)
    report["bins"] = [{"conf": [lo, hi], "predictions": int(m.sum()),
                       **{f"within_{t:g}m": float(np.mean(alld[m] < t)) if m.any() else None for t in (1, 2, 3)}}
                      for lo, hi in BINS for m in [(allc >= lo) & (allc < hi)]]
    print(f"{args.ckpt} on {args.split} ({len(frames)} frames)")
    for key in ("DET_l", "DET_l_oracle_scores", "DET_l_false_positives_zeroed", "DET_l_ranked_by_distance"):
        print(f"  {key:30s} {report[key]:.4f}")
    for r, v in report["DET_l_nms"].items():
        print(f"  {'DET_l after lane NMS ' + r + ' m':30s} {v:.4f}")
    for b in report["bins"]:
        print(f"  conf [{b['conf'][0]:.1f}, {b['conf'][1]:.1f}): {b['predictions']:5d} predictions, within 1/2/3 m "
              + " / ".join("  - " if b[f"within_{t}m"] is None else f"{b[f'within_{t}m']:.2f}" for t in (1, 2, 3)))
    if args.out:
        atomic_write_json(args.out, report, indent=1)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

"""Lane confidences rescored with the BEV centerline heatmap (`model.lane_rescore`), at several weights.

    .venv/bin/python benchmarks/lane_rescoring.py --ckpt RUN/last.pt --data DATA [--split val]
        [--weights 0 0.25 0.5 0.75 1] [--out OUT.json] [--figure OUT.png [--figure-weight W]]

The checkpoint runs once over DATA's split (it needs `model.bev_seg = true`, which trains the dense
head). Each weight W then scores the same predictions with the confidence
`sigmoid(lane_logits)^(1 - W) * lane_heat^W` (`hgeo.models.model.lane_heat`: the heatmap's mean
along the lane), as `model.lane_rescore = W` would at inference, with the official metrics
(`hgeo.metrics.evaluate_centerline`). W = 0 is the model's own confidence. Also printed: the
share of the predictions that lie within 3 m of a GT lane among the top-ranked (the 13 highest of
each frame, about the GT count), for each W. `--figure` draws the frame whose top 13 gain or lose the
most lanes within 3 m by the rescoring (`--figure-weight`), ties broken by the GT count: the
heatmap, the GT lanes and each ranking's top 13, green within 3 m of a GT lane, red beyond.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
import torch

from hgeo import diagnostics as dg
from hgeo.metrics import evaluate_centerline
from hgeo.models.model import rescore
from hgeo.train.evaluate import open_split, predict
from hgeo.train.submission import submission
from simdata.files import atomic_write_json

TOP_K = 13


def rescored(results: dict, heat: dict, weight: float) -> dict:
    """A copy of the per-frame `results` (`hgeo.train.evaluate.predict`, every query kept, in query
    order) with each lane's confidence rescored (`hgeo.models.model.rescore`) with its frame's `heat` row."""
    out = {}
    for token, r in results.items():
        p = r["predictions"]
        conf = rescore(np.array([lane["confidence"] for lane in p["lane_centerline"]], np.float64), heat[token], weight)
        lanes = [{**lane, "confidence": float(c)} for lane, c in zip(p["lane_centerline"], conf)]
        out[token] = {"predictions": {**p, "lane_centerline": lanes}}
    return out


def top_hits(frame: dict, conf: np.ndarray, k: int = TOP_K, radius: float = 3.0) -> int:
    """How many of a `dg.lane_frames` frame's `k` best lanes by `conf` (one per prediction) lie
    within `radius` metres (discrete Fréchet) of a GT lane."""
    if not len(conf) or not frame["frechet"].size:
        return 0
    return int((frame["frechet"].min(0)[np.argsort(-np.asarray(conf), kind="stable")[:k]] < radius).sum())


def top_precision(frames: list[dict], confs: list, k: int = TOP_K) -> float:
    """Share of each frame's `k` highest-`confs` predictions within 3 m of some GT lane, over
    `dg.lane_frames` frames."""
    return sum(top_hits(f, c, k) for f, c in zip(frames, confs)) / max(sum(min(k, len(c)) for c in confs), 1)


def figure(path: Path, frame: dict, heatmap: np.ndarray, heat: np.ndarray, weight: float, x_range, y_range) -> None:
    """Two BEV panels of one `dg.lane_frames` frame over its `heatmap` (h, w) in [0, 1]: the top
    `TOP_K` lanes by the model's confidence and by the confidence rescored with `weight`."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from simdata.files import atomic_write_figure

    conf = np.asarray(frame["conf"], np.float64)
    near = frame["frechet"].min(0) < 3.0 if frame["frechet"].size else np.zeros(len(conf), bool)
    ext = [y_range[1], y_range[0], x_range[0], x_range[1]]  # column 0 left, row 0 front
    fig, axes = plt.subplots(1, 2, figsize=(6.4, 6.0))
    for ax, w in zip(axes, (0.0, weight)):
        score = rescore(conf, heat, w)
        top = np.argsort(-score, kind="stable")[:TOP_K]
        ax.imshow(heatmap, cmap="gray", vmin=0, vmax=1, extent=ext)
        for g in frame["gts"]:
            ax.plot(g[:, 1], g[:, 0], color="c", lw=2.5, alpha=0.6)
        for i in top:
            p = frame["preds"][i]
            ax.plot(p[:, 1], p[:, 0], color="g" if near[i] else "r", lw=1.2)
        ax.set_title(f"top {TOP_K}, W = {w:g}: {int(near[top].sum())} within 3 m", fontsize=8)
        ax.set_xlim(ext[0], ext[1])
        ax.set_ylim(ext[2], ext[3])
        ax.tick_params(labelsize=6)
    fig.suptitle(f"{'/'.join(frame['token'])}: heatmap (grey), GT lanes (cyan)", fontsize=8)
    fig.tight_layout()
    atomic_write_figure(path, fig, dpi=110)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--ckpt", type=Path, required=True)
    ap.add_argument("--data", type=Path, required=True)
    ap.add_argument("--split", default="val")
    ap.add_argument("--weights", type=float, nargs="+", default=[0.0, 0.25, 0.5, 0.75, 1.0])
    ap.add_argument("--out", type=Path)
    ap.add_argument("--figure", type=Path)
    ap.add_argument("--figure-weight", type=float, default=0.5)
    args = ap.parse_args(argv)

    model, cfg, _state, gt, ds, loader, device = open_split(args.ckpt, args.data, args.split, device="cpu")
    if not cfg.model.bev_seg:
        raise SystemExit(f"{args.ckpt}: model.bev_seg is false, so the model has no BEV centerline heatmap to rescore with")
    heat: dict = {}
    maps: dict = {}

    def keep_heat(outputs, batch):
        for b, token in enumerate(batch.tokens):
            heat[tuple(token)] = outputs["lane_heat"][b].float().cpu().numpy()
            maps[tuple(token)] = outputs["bev_seg"][b].float().sigmoid().cpu().numpy()

    with torch.no_grad():
        results = predict(model, loader, device, progress=True, cameras=ds.cameras, on_outputs=keep_heat)
    results = {t: r for t, r in results.items() if t in gt}
    report = {"ckpt": str(args.ckpt), "split": args.split, "frames": len(results), "weights": {}}
    print(f"{args.ckpt} on {args.split} ({len(results)} frames)")
    print(f"  {'W':>5s} {'DET_l':>7s} {'TOP_ll':>7s} {'OLS':>7s}  top-{TOP_K} within 3 m")
    frames = dg.lane_frames(gt, submission(results), args.split)  # the geometry, once: only the scores change
    own = [np.asarray(f["conf"], np.float64) for f in frames]
    for w in args.weights:
        metrics = {k: float(v) for k, v in
                   evaluate_centerline(gt, submission(rescored(results, heat, w)), split=args.split).items()}
        metrics[f"top{TOP_K}_within_3m"] = top_precision(
            frames, [rescore(c, heat[tuple(f["token"])], w) for f, c in zip(frames, own)])
        report["weights"][f"{w:g}"] = metrics
        print(f"  {w:5.2f} {metrics['DET_l']:7.4f} {metrics['TOP_ll']:7.4f} {metrics['OLS']:7.4f}  "
              f"{metrics[f'top{TOP_K}_within_3m']:.3f}")
    if args.out:
        atomic_write_json(args.out, report, indent=1)
    if args.figure:
        w = args.figure_weight
        change = [abs(top_hits(f, rescore(c, heat[tuple(f["token"])], w)) - top_hits(f, c)) for f, c in zip(frames, own)]
        i = max(range(len(frames)), key=lambda i: (change[i], len(frames[i]["gts"])))
        f, t = frames[i], tuple(frames[i]["token"])
        figure(args.figure, f, maps[t], heat[t], args.figure_weight, cfg.model.x_range, cfg.model.y_range)
        print(f"wrote {args.figure}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

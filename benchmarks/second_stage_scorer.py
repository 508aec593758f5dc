"""A learned second-stage lane scorer, fitted on road networks the lane model never saw.

    .venv/bin/python benchmarks/second_stage_scorer.py --ckpt 'RUN_{seed}/last.pt' [--seeds 0 1 2] \
        --calib DATA_A:train DATA_A:val [DATA_B:train ...] --data DATA [--split val] \
        [--features geo,heat,emb,logit] [--out OUT.json]

A lane model's confidence is learnt on its training networks, where its lanes are mostly right; on an
unseen network it scores wrong lanes like right ones (`benchmarks/lane_scoring.py`). This asks whether
a second stage that has *seen* the model err can tell them apart. For each seed, the checkpoint runs
over every `--calib` split (DATA:SPLIT, networks that are neither in its train split nor in the scored
one) and over DATA's `--split`; each of its queries gets a feature row:

* `logit`: the model's lane logit;
* `heat`: the dense BEV centerline head's mean along the lane (`hgeo.models.model.lane_heat`; needs
  `model.bev_seg`);
* `emb`: the last decoder layer's query vector;
* `geo`: the lane read against the frame's road-structure prior (the model's input with
  `bev_input = "prior"`): each class's mean and maximum along the lane, the divider and road-boundary
  evidence 1.6 m to its left, to its right and on it, the share of its points inside the IPM range,
  its length, end points, turn and nearest range, and how many higher-scored lanes lie within 2 m.

A logistic regression (standardised features, full-batch AdamW, seeded) is fitted on the calibration
queries with the soft target "share of DET_l's thresholds (1, 2, 3 m) within which the lane lies of
its nearest GT lane" (discrete Fréchet), and the scored split is ranked by: the model's confidence,
the scorer's, and their geometric mean. DET_l (`hgeo.diagnostics.det_l`, the official computation)
of each, per seed, mean [95 % t] and the paired difference to the model's own, with its verdict; also
DET_l ranked by the true distance (what a perfect scorer would reach). Not a switch of the model.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
import torch

from hgeo import diagnostics as dg
from hgeo.experiment.stats import paired_difference, t_interval, verdict
from hgeo.metrics.distances import pairwise_frechet
from hgeo.train.evaluate import open_split, predict
from hgeo.train.submission import submission
from simdata.files import atomic_write_json

GROUPS = ("logit", "heat", "emb", "geo")
THRESHOLDS = (1.0, 2.0, 3.0)  # DET_l's
OFFSET = 1.6  # metres to a lane's side where its markings are looked for (half a SUMO lane, 3.2 m)


def sample_bev(grid: np.ndarray, points_ego: np.ndarray, bev_range) -> np.ndarray:
    """Nearest-cell values of a BEV grid at ego points; 0 outside the grid.

    Args:
        grid: (..., H, W); row 0 at x = +x_half (front), column 0 at y = +y_half (left).
        points_ego: (N, 2) x, y metres.
        bev_range: (x_half, y_half) metres.

    Returns:
        (..., N) float32.
    """
    H, W = grid.shape[-2:]
    xh, yh = bev_range
    r = np.floor((xh - points_ego[:, 0]) * H / (2 * xh)).astype(int)
    c = np.floor((yh - points_ego[:, 1]) * W / (2 * yh)).astype(int)
    ok = (r >= 0) & (r < H) & (c >= 0) & (c < W)
    out = np.zeros(grid.shape[:-2] + (len(points_ego),), np.float32)
    out[..., ok] = grid[..., r[ok], c[ok]]
    return out


def geometry_features(lanes: list, conf: np.ndarray, prior_bev: np.ndarray, data_cfg) -> np.ndarray:
    """Per lane, how it sits on the frame's road-structure prior (the module docstring's `geo`).

    Args:
        lanes: P polylines (n, 3), ego metres.
        conf: (P,) the model's confidences.
        prior_bev: (C, H, W) the frame's prior, classes in the order of `data_cfg.prior.classes`
            (the first two: divider, road boundary).
        data_cfg: the run's `DataConfig` (`bev_range`, `ipm_range`).

    Returns:
        (P, 2 C + 14) float32.
    """
    P = np.clip(prior_bev, 0.0, 1.0).astype(np.float32)
    near = torch.nn.functional.max_pool2d(torch.from_numpy(P[:2])[None], 3, 1, 1)[0].numpy()
    marks = near.max(0)  # divider or road boundary, within one cell
    conf = np.asarray(conf, np.float64)
    dist = pairwise_frechet(lanes, lanes) if len(lanes) > 1 else np.zeros((len(lanes), len(lanes)))
    ipx, ipy = data_cfg.ipm_range
    rows = []
    for i, lane in enumerate(lanes):
        xy = np.asarray(lane, np.float64)[:, :2]
        tangent = np.gradient(xy, axis=0)
        tangent /= np.linalg.norm(tangent, axis=1, keepdims=True) + 1e-9
        normal = np.stack([-tangent[:, 1], tangent[:, 0]], 1)  # to the left
        on = sample_bev(P, xy, data_cfg.bev_range)
        left = sample_bev(marks, xy + OFFSET * normal, data_cfg.bev_range)
        right = sample_bev(marks, xy - OFFSET * normal, data_cfg.bev_range)
        centre = sample_bev(marks, xy, data_cfg.bev_range)
        h0, h1 = (np.arctan2(t[1], t[0]) for t in (tangent[0], tangent[-1]))
        higher = [j for j in range(len(lanes)) if j != i and dist[i, j] < 2.0 and conf[j] > conf[i]]
        rows.append([*on.mean(1), *on.max(1), left.mean(), right.mean(), np.minimum(left, right).mean(), centre.mean(),
                     ((np.abs(xy[:, 0]) < ipx) & (np.abs(xy[:, 1]) < ipy)).mean(),
                     np.linalg.norm(np.diff(xy, axis=0), axis=1).sum(), xy[0, 0], xy[-1, 0], abs(xy[0, 1]),
                     abs(xy[-1, 1]), abs((h1 - h0 + np.pi) % (2 * np.pi) - np.pi), np.linalg.norm(xy, axis=1).min(),
                     len(higher), conf[higher].max() if higher else 0.0])
    return np.asarray(rows, np.float32).reshape(len(lanes), -1)


def split_features(ckpt: Path, data: Path, split: str, groups: tuple[str, ...]) -> dict:
    """The checkpoint's lanes on one split, with one feature row per query.

    Returns:
        {'frames': `dg.lane_frames` of the split, 'X': (queries, F) float32 in frame then query order,
        'nearest': (queries,) metres to the nearest GT lane (inf without GT), 'frame': (queries,) the
        frame index}.
    """
    model, cfg, _state, gt, ds, loader, device = open_split(ckpt, data, split, device="cpu")
    if "heat" in groups and not cfg.model.bev_seg:
        raise SystemExit(f"{ckpt}: model.bev_seg is false, so there is no BEV heatmap for the 'heat' features")
    extra: dict = {}
    captured: dict = {}
    hook = model.decoder.register_forward_hook(lambda _m, _i, out: captured.__setitem__("q", out[1]))

    def keep(outputs, batch):
        for b, token in enumerate(batch.tokens):
            extra[tuple(token)] = {
                "logit": outputs["lane_logits"][b].float().reshape(-1, 1).numpy(),
                "heat": outputs["lane_heat"][b].float().reshape(-1, 1).numpy() if "lane_heat" in outputs else None,
                "emb": captured["q"][b].float().numpy(),
                "prior": batch.prior_bev[b].float().numpy()}  # what the model read, not read again

    with torch.no_grad():
        results = predict(model, loader, device, progress=False, cameras=ds.cameras, on_outputs=keep)
    hook.remove()
    results = {t: r for t, r in results.items() if t in gt}
    frames = dg.lane_frames(gt, submission(results), split)
    X, nearest, frame = [], [], []
    for k, f in enumerate(frames):
        t = tuple(f["token"])
        parts = []
        for g in groups:
            if g == "geo":
                parts.append(geometry_features(f["preds"], f["conf"], extra[t]["prior"], cfg.data))
            else:
                parts.append(extra[t][g])
        X.append(np.concatenate(parts, 1))
        nearest.append(f["frechet"].min(0) if f["frechet"].size else np.full(len(f["preds"]), np.inf))
        frame.append(np.full(len(f["preds"]), k))
    return {"frames": frames, "X": np.concatenate(X).astype(np.float32), "nearest": np.concatenate(nearest),
            "frame": np.concatenate(frame)}


def soft_target(nearest: np.ndarray) -> np.ndarray:
    """(Q,) metres -> (Q,) the share of DET_l's thresholds the lane lies within."""
    return np.mean([nearest < t for t in THRESHOLDS], 0).astype(np.float32)


def fit_scorer(X: np.ndarray, y: np.ndarray, seed: int, steps: int = 800, weight_decay: float = 1e-2):
    """A logistic regression of soft targets y (Q,) on X (Q, F); returns X' (Q', F) -> (Q',) scores."""
    gen = torch.Generator().manual_seed(seed)
    mu, sd = X.mean(0), X.std(0) + 1e-6
    lin = torch.nn.Linear(X.shape[1], 1)
    with torch.no_grad():
        lin.weight.copy_(torch.randn(lin.weight.shape, generator=gen) * 0.01)
        lin.bias.zero_()
    xs, ys = torch.from_numpy((X - mu) / sd), torch.from_numpy(y)
    opt = torch.optim.AdamW(lin.parameters(), lr=1e-2, weight_decay=weight_decay)
    for _ in range(steps):
        opt.zero_grad()
        torch.nn.functional.binary_cross_entropy_with_logits(lin(xs)[:, 0], ys).backward()
        opt.step()

    def score(Z: np.ndarray) -> np.ndarray:
        with torch.no_grad():
            return torch.sigmoid(lin(torch.from_numpy((Z - mu) / sd))[:, 0]).numpy().astype(np.float64)
    return score


def det_l_of(split: dict, scores: np.ndarray) -> float:
    """DET_l of a `split_features` split ranked by `scores` (one per query)."""
    frames = split["frames"]
    return dg.det_l(dg.lane_matrices(frames), [scores[split["frame"] == k] for k in range(len(frames))])


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--ckpt", required=True, help="checkpoint path; {seed} is replaced by each seed")
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    ap.add_argument("--calib", nargs="+", required=True, help="DATA:SPLIT of networks the model never saw")
    ap.add_argument("--data", type=Path, required=True)
    ap.add_argument("--split", default="val")
    ap.add_argument("--features", default=",".join(GROUPS))
    ap.add_argument("--out", type=Path)
    args = ap.parse_args(argv)
    groups = tuple(g for g in args.features.split(",") if g)
    if not groups or any(g not in GROUPS for g in groups):
        raise SystemExit(f"--features: expected a comma-separated subset of {','.join(GROUPS)}, got {args.features!r}")
    calib = []
    for c in args.calib:
        root, sep, split = c.rpartition(":")
        if not sep or not root or not split:
            raise SystemExit(f"--calib: expected DATA:SPLIT, got {c!r}")
        calib.append((Path(root), split))

    torch.set_num_threads(1)
    arms = ("own", "scorer", "geometric_mean", "ranked_by_distance")
    per_seed: dict = {a: {} for a in arms}
    for seed in args.seeds:
        ckpt = Path(args.ckpt.format(seed=seed))
        cal = [split_features(ckpt, root, split, groups) for root, split in calib]
        X = np.concatenate([c["X"] for c in cal])
        y = soft_target(np.concatenate([c["nearest"] for c in cal]))
        test = split_features(ckpt, args.data, args.split, groups)
        own = np.asarray(np.concatenate([f["conf"] for f in test["frames"]]), np.float64)
        learnt = fit_scorer(X, y, seed)(test["X"])
        for arm, s in (("own", own), ("scorer", learnt), ("geometric_mean", np.sqrt(learnt * own)),
                       ("ranked_by_distance", -test["nearest"])):
            per_seed[arm][seed] = det_l_of(test, s)
        print(f"seed {seed}: {len(y)} calibration queries ({sum(len(c['frames']) for c in cal)} frames), "
              f"{X.shape[1]} features; {args.split} DET_l " + " / ".join(f"{a} {per_seed[a][seed]:.4f}" for a in arms))
    report = {"ckpt": args.ckpt, "seeds": args.seeds, "calib": args.calib, "data": str(args.data), "split": args.split,
              "features": list(groups), "DET_l": {}}
    print(f"\n{args.split} DET_l over seeds {args.seeds}, features {','.join(groups)}")
    for arm in arms:
        iv = t_interval(list(per_seed[arm].values()))
        entry = {"per_seed": per_seed[arm], **iv.to_dict()}
        line = f"  {arm:20s} {iv.mean:.4f} [{iv.low:.4f}, {iv.high:.4f}]"
        if arm != "own":
            d = paired_difference(per_seed[arm], per_seed["own"])
            entry["minus_own"] = {**d.to_dict(), "verdict": verdict(d)}
            line += f"   minus own {d.mean:+.4f} [{d.low:+.4f}, {d.high:+.4f}] {verdict(d)}"
        report["DET_l"][arm] = entry
        print(line)
    if args.out:
        atomic_write_json(args.out, report, indent=1, allow_nan=True)  # one seed: no interval (NaN)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

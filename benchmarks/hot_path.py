"""Training seconds per step with the priors computed at every load (no prior cache), and the losses.

    .venv/bin/python benchmarks/hot_path.py [--baseline TREE] [--data DIR] [--scene configs/overfit_scene.toml]
                                            [--frames 4] [--steps 8] [--repeats 3] [--out FILE.json]

Trains configs/tiny.toml (GCL on) on the train split of DIR (generated from ``--scene`` with seed 3
when DIR holds no dataset) with ``prior.source = "noisy"`` (the default prior), ``prior.cache`` off and
``train.cache_in_memory`` off, so that every step loads its frames: the noisy prior's strength search,
the IPM warps and the GCL grouping run as an uncached run runs them. Each repeat is a fresh run of
``--steps`` steps in one process (``hgeo.train.loop.train``); s/step is its wall time over the steps
(data loading included). Also times ``OpenLaneDataset.__getitem__`` of every frame in a first and a
second pass over the split (the second pass reuses what a dataset keeps per frame).

Every repeat runs in a fresh process. ``--baseline TREE`` (an export of another commit, e.g.
``git archive REV | tar -x -C TREE``) runs the same repeats with that tree's ``hgeo`` on the import
path, alternating with this tree's, so that both see the same machine load; then it prints the
ratios of the medians and whether the two trees logged identical losses (every key of every step).
Prints the machine's load average before and after, and the medians; ``--out`` writes it all as JSON.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from dataclasses import replace
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
TINY = ROOT / "configs" / "tiny.toml"
SCENE = ROOT / "configs" / "overfit_scene.toml"


def dataset(data: Path, scene: Path, frames: int) -> Path:
    """The dataset at ``data``, generated from ``scene`` (seed 3, split train) when absent."""
    from simdata.generate import GenerateJob, generate

    if not any(data.glob("data_dict_*")):
        generate(GenerateJob(scene=str(scene), out=data, split="train", frames=frames, segments=1, seed=3,
                             render=True), progress=False)
    return data


def config(steps: int):
    """configs/tiny.toml with the noisy prior, no prior cache, no memory cache."""
    from hgeo.train.config import Config

    cfg = Config.load(TINY)
    prior = replace(cfg.data.prior, source="noisy", cache=False)
    return replace(cfg, data=replace(cfg.data, prior=prior),
                   train=replace(cfg.train, cache_in_memory=False, steps=steps, log_interval=1,
                                 ckpt_interval=steps))


def load_passes(data: Path, cfg) -> list[float]:
    """Seconds of ``ds[i]`` over every frame, first pass then second pass (one dataset)."""
    from hgeo.data import OpenLaneDataset

    ds = OpenLaneDataset(data, "train", cfg.data)
    out = []
    for _ in range(2):
        t0 = time.perf_counter()
        for i in range(len(ds)):
            ds[i]
        out.append((time.perf_counter() - t0) / len(ds))
    return out


def train_once(data: Path, cfg, steps: int) -> tuple[float, list[dict]]:
    """(s/step, the metrics.jsonl records) of one fresh run."""
    import torch

    from hgeo.data.dataset import with_dataset_cameras
    from hgeo.train.loop import train

    torch.use_deterministic_algorithms(True)
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        train(with_dataset_cameras(cfg, data), data, Path(tmp) / "run", progress=False)
        dt = (time.perf_counter() - t0) / steps
        recs = [json.loads(line) for line in (Path(tmp) / "run" / "metrics.jsonl").read_text().splitlines()]
    return dt, recs


def losses_of(records: list[dict]) -> list[dict]:
    drop = ("seconds", "lr", "grad_norm", "epoch")
    return [{k: v for k, v in r.items() if k not in drop} for r in records]


def measure(data: Path, steps: int) -> dict:
    """One repeat in this process: the two load passes and one training run."""
    import torch

    torch.set_num_threads(int(os.environ.get("OMP_NUM_THREADS", "1")))
    cfg = config(steps)
    load = load_passes(data, cfg)
    dt, recs = train_once(data, cfg, steps)
    return {"load_first_pass_s": load[0], "load_second_pass_s": load[1], "s_per_step": dt, "losses": losses_of(recs)}


def repeat(tree: Path, data: Path, steps: int) -> dict:
    """``measure`` in a fresh process importing ``hgeo`` from ``tree``."""
    env = {**os.environ, "PYTHONPATH": str(tree)}
    code = (f"import json, sys; sys.path.insert(1, {str(ROOT / 'benchmarks')!r}); import hot_path, hgeo; "
            f"assert hgeo.__file__.startswith({str(tree)!r}), hgeo.__file__; "
            f"print(json.dumps(hot_path.measure(__import__('pathlib').Path({str(data)!r}), {steps})))")
    run = subprocess.run([sys.executable, "-c", code], env=env, cwd=tree, capture_output=True, text=True,
                         check=False)  # cwd: `-c` puts it first on sys.path
    if run.returncode:
        raise SystemExit(f"hot_path: the repeat on {tree} failed: {run.stderr.strip().splitlines()[-1:]}")
    return json.loads(run.stdout.strip().splitlines()[-1])


def summary(rows: list[dict]) -> dict:
    med = {k: statistics.median(r[k] for r in rows) for k in ("s_per_step", "load_first_pass_s", "load_second_pass_s")}
    return {**med, "rows": [{k: v for k, v in r.items() if k != "losses"} for r in rows],
            "same_losses_across_repeats": all(r["losses"] == rows[0]["losses"] for r in rows),
            "losses": rows[0]["losses"]}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--baseline", type=Path, default=None, help="another tree to compare with (its hgeo/)")
    ap.add_argument("--data", type=Path, default=None, help="dataset folder (default: a temporary one)")
    ap.add_argument("--scene", type=Path, default=SCENE)
    ap.add_argument("--frames", type=int, default=4)
    ap.add_argument("--steps", type=int, default=8)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--out", type=Path, default=None)
    args = ap.parse_args(argv)

    trees = {"this": ROOT} | ({"baseline": args.baseline.resolve()} if args.baseline else {})
    load_before = os.getloadavg()
    with tempfile.TemporaryDirectory() as tmp:
        data = dataset(args.data or Path(tmp) / "data", args.scene, args.frames)
        rows: dict[str, list] = {name: [] for name in trees}
        for _ in range(args.repeats):
            for name, tree in trees.items():
                rows[name].append(repeat(tree, data, args.steps))
    res = {"load_avg_before": load_before, "load_avg_after": os.getloadavg(), "steps": args.steps,
           "repeats": args.repeats, "data": str(args.data or "(temporary)"),
           **{name: summary(r) for name, r in rows.items()}}
    print(f"load average (1, 5, 15 min): before {', '.join(f'{x:.2f}' for x in load_before)}; "
          f"after {', '.join(f'{x:.2f}' for x in res['load_avg_after'])}")
    for name, tree in trees.items():
        r = res[name]
        print(f"{name} ({tree}): median {r['s_per_step']:.3f} s/step ({args.repeats} runs of {args.steps} steps: "
              f"{', '.join(f'{x:.3f}' for x in (row['s_per_step'] for row in r['rows']))}); __getitem__ first pass "
              f"{r['load_first_pass_s']:.3f} s/frame, second pass {r['load_second_pass_s']:.3f} s/frame; "
              f"final loss {r['losses'][-1]['loss']:.6f}; the same losses in every repeat: "
              f"{r['same_losses_across_repeats']}")
    if args.baseline:
        a, b = res["baseline"], res["this"]
        same = a["losses"] == b["losses"]
        diff = [k for x, y in zip(a["losses"], b["losses"]) for k in x if x.get(k) != y.get(k)]
        print(f"ratio baseline / this: s/step x{a['s_per_step'] / b['s_per_step']:.2f}, first-pass load "
              f"x{a['load_first_pass_s'] / b['load_first_pass_s']:.2f}, second-pass load "
              f"x{a['load_second_pass_s'] / b['load_second_pass_s']:.2f}; logged losses identical "
              f"({len(b['losses'])} steps, every key): {same}"
              + ("" if same else f" (first differing key: {diff[0] if diff else 'record count'})"))
    if args.out:
        args.out.write_text(json.dumps(res, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())

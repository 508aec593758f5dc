"""Lane instances: 1-to-1 continuation cuts inside the crop, SUMO's pieces against merged chains.

    .venv/bin/python benchmarks/lane_instances.py [--segments 3] [--frames 8] [--seed 13]
                                                  [--presets straight,curve,highway_merge,fork,default]

Generates every preset twice without rendering (``--no-render``), once with
``--set annotation.lane_instances="sumo"`` (one centerline per SUMO lane, the rule before the merge)
and once with ``"merged"`` (the default: chains of 1-to-1 continuations are one lane), and prints
per preset and rule: centerlines, centerlines per frame, the median centerline length, the 1-to-1
cuts inside the crop (``simdata.validate.one_to_one_cuts``) and their share of the centerlines,
lane segments per frame, and the problems ``simdata validate`` finds in the merged data.
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

import numpy as np

from simdata.invoke import generate
from simdata.stats import dataset_stats
from simdata.validate import validate

RULES = ("sumo", "merged")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--segments", type=int, default=3)
    parser.add_argument("--frames", type=int, default=8)
    parser.add_argument("--seed", type=int, default=13)
    parser.add_argument("--presets", default="straight,curve,highway_merge,fork,default")
    args = parser.parse_args()
    print(f"{args.segments} segments x {args.frames} frames per preset, seed {args.seed}, not rendered")
    print(f"{'preset':<14} {'rule':<7} {'lanes':>6} {'/frame':>7} {'median m':>9} {'1-1 cuts':>9} {'share':>7} "
          f"{'ls/frame':>9} {'validate':>9}")
    totals = {rule: [0, 0] for rule in RULES}
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        for name in args.presets.split(","):
            for rule in RULES:
                out = tmp / f"{name}_{rule}"
                generate(name, out, frames=args.frames, segments=args.segments, seed=args.seed, render=False,
                         sets={"annotation.lane_instances": rule})
                st = dataset_stats(out)
                n = len(st.centerline_lengths)
                totals[rule][0] += st.one_to_one_cuts
                totals[rule][1] += n
                problems = len(validate(out).problems) if rule == "merged" else "-"
                share = 100.0 * st.one_to_one_cuts / n if n else 0.0
                print(f"{name:<14} {rule:<7} {n:>6} {np.mean(st.lanes_per_frame):>7.1f} "
                      f"{np.median(st.centerline_lengths):>9.1f} {st.one_to_one_cuts:>9} {share:>6.1f}% "
                      f"{np.mean(st.lane_segments_per_frame):>9.1f} {problems:>9}")
    for rule, (cuts, n) in totals.items():
        print(f"all presets, {rule}: {cuts} of {n} centerlines end at a 1-to-1 cut inside the crop "
              f"({100.0 * cuts / max(n, 1):.1f} %)")


if __name__ == "__main__":
    main()

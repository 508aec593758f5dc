"""Junctions in view: how often the feature of a family is inside the ego's 51.2 m BEV crop.

    .venv/bin/python benchmarks/junction_in_view.py [--presets crossroad t_junction ...]
                                                    [--segments 10] [--frames 6] [--seed 0]

Generates each preset (ground truth only, ``--no-render``) and prints, per preset, the fraction of
frames that have

* a connector lane (``is_intersection_or_connector``; what ``simdata stats`` reports),
* a feature node of the network (``simdata.drive.is_feature``: a junction, a roundabout entry, a
  merge or a fork) inside the crop ([-51.2, 51.2] x [-25.6, 25.6] m in the ego frame),
* lane geometry behind the ego (a centerline point at x < -25 m: road under the rear cameras),

and the frames written against those asked for.
"""

from __future__ import annotations

import argparse
import json
import tempfile
from pathlib import Path

import numpy as np
import sumolib

from simdata.bev_raster import X_RANGE, Y_RANGE
from simdata.drive import is_feature
from simdata.generate import GenerateJob, generate
from simdata.manifest import load_manifest, split_segments
from simdata.stats import dataset_stats

PRESETS = ("crossroad", "t_junction", "roundabout", "grid", "random", "highway_merge", "fork")
CROP = (X_RANGE, Y_RANGE)
BEHIND_X = -25.0


def _frame_checks(root: Path) -> tuple[int, int, int]:
    """(frames, frames with a feature node in the crop, frames with road behind the ego)."""
    manifest = load_manifest(root)
    frames = feature = behind = 0
    for split in manifest["splits"]:
        for seg, names in split_segments(manifest, split).items():
            seg_dir = root / split / seg
            net = sumolib.net.readNet(str(next((seg_dir / "sumo").glob("*.net.xml"))))
            nodes = np.array([[*n.getCoord()[:2], 0.0] for n in net.getNodes() if is_feature(n)]).reshape(-1, 3)
            for name in names:
                meta = json.loads((seg_dir / "info" / name).read_text())
                R = np.asarray(meta["pose"]["rotation"])
                t = np.asarray(meta["pose"]["translation"])
                local = (nodes - [t[0], t[1], 0.0])[:, :2] @ R[:2, :2]  # R^T (p - t) in the ground plane
                inside = ((local[:, 0] >= CROP[0][0]) & (local[:, 0] <= CROP[0][1])
                          & (local[:, 1] >= CROP[1][0]) & (local[:, 1] <= CROP[1][1]))
                lanes = meta["annotation"]["lane_centerline"]
                frames += 1
                feature += bool(inside.any())
                behind += any(min(p[0] for p in lane["points"]) < BEHIND_X for lane in lanes)
    return frames, feature, behind


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--presets", nargs="+", default=list(PRESETS))
    ap.add_argument("--segments", type=int, default=10)
    ap.add_argument("--frames", type=int, default=6)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    print(f"{args.segments} segments x {args.frames} frames per preset, seed {args.seed}, ground truth only")
    print(f"{'preset':<14} {'connector':>10} {'feature':>9} {'behind':>8} {'frames':>9}")
    with tempfile.TemporaryDirectory() as tmp:
        for preset in args.presets:
            out = Path(tmp) / preset
            generate(GenerateJob(scene=preset, out=out, split="train", frames=args.frames, segments=args.segments,
                                 seed=args.seed, render=False), progress=False)
            st = dataset_stats(out)
            n, feature, behind = _frame_checks(out)
            asked = args.segments * args.frames
            print(f"{preset:<14} {st.connector_frames / n:>10.0%} {feature / n:>9.0%} {behind / n:>8.0%} "
                  f"{n:>4}/{asked:<4}")


if __name__ == "__main__":
    main()

"""Generation throughput: frames per second of `simdata generate`, ground truth only and rendered.

    .venv/bin/python benchmarks/generate.py [--repeats 3] [--segments 4] [--frames 10]

Prints, per configuration, the median wall time over the repeats, frames per second and the ratio
to the single-worker run. The default preset (a mixture of every family) is used throughout;
rendering is six cameras at 640x360, 16 spp.
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from pathlib import Path

from simdata.generate import GenerateJob, generate


def _time(repeats: int, **job) -> float:
    times = []
    for r in range(repeats):
        with tempfile.TemporaryDirectory() as tmp:
            start = time.perf_counter()
            generate(GenerateJob(scene="default", out=Path(tmp) / "d", split="train", seed=r, **job), progress=False)
            times.append(time.perf_counter() - start)
    return statistics.median(times)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--segments", type=int, default=4)
    parser.add_argument("--frames", type=int, default=10)
    args = parser.parse_args()
    frames = args.segments * args.frames
    rows = [("ground truth, 1 worker", {"workers": 1, "render": False}),
            ("ground truth, 2 workers", {"workers": 2, "render": False}),
            ("rendered, 1 worker", {"workers": 1, "render": True}),
            ("rendered, 2 workers", {"workers": 2, "render": True})]
    base = {}
    print(f"default preset, {args.segments} segments x {args.frames} frames, median of {args.repeats}")
    for name, job in rows:
        wall = _time(args.repeats, segments=args.segments, frames=args.frames, **job)
        kind = "rendered" if job["render"] else "gt"
        base.setdefault(kind, wall)
        print(f"  {name:26s} {wall:7.2f} s  {frames / wall:6.2f} frames/s  speed-up x{base[kind] / wall:.2f}")


if __name__ == "__main__":
    main()

"""Generation throughput and memory: frames/s of `simdata generate` for 1 and 2 workers.

    .venv/bin/python benchmarks/generate.py [--repeats 1] [--segments 4] [--frames 5] [--no-gt]

The default preset (a mixture of every family, rendered: six cameras at 640x360, 16 spp) is used
throughout. Prints, per configuration, the median wall time over the repeats, frames per second,
the ratio to the single-worker run, the peak RSS of each worker process, and the largest growth of
a worker's RSS between the first and the last frame of a segment (memory must not grow with the
number of frames). With 1 worker drjit renders on every core (``render_threads`` = cores / workers),
so the 2-worker ratio measures what process parallelism adds on top of drjit's own threads.
"""

from __future__ import annotations

import argparse
import os
import statistics
import tempfile
import time
from pathlib import Path

from simdata.generate import GenerateJob, generate


def _run(repeats: int, **job) -> tuple[float, dict[int, float], float]:
    """(median wall s, {worker pid: peak RSS MiB}, max RSS growth first -> last frame, MiB)."""
    times, peak, growth = [], {}, 0.0
    for r in range(repeats):
        with tempfile.TemporaryDirectory() as tmp:
            start = time.perf_counter()
            summary = generate(GenerateJob(scene="default", out=Path(tmp) / "d", split="train", seed=r, **job),
                               progress=False)
            times.append(time.perf_counter() - start)
        for pid, rss in summary.worker_rss_mib.values():
            peak[pid] = max(peak.get(pid, 0.0), rss)
        for first, last in summary.frame_rss_mib.values():
            if first is not None and last is not None:
                growth = max(growth, last - first)
    return statistics.median(times), peak, growth


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--repeats", type=int, default=1)
    parser.add_argument("--segments", type=int, default=4)
    parser.add_argument("--frames", type=int, default=5)
    parser.add_argument("--no-gt", action="store_true", help="skip the ground-truth-only rows")
    args = parser.parse_args()
    frames = args.segments * args.frames
    rows = [("rendered, 1 worker", {"workers": 1, "render": True}),
            ("rendered, 2 workers", {"workers": 2, "render": True})]
    if not args.no_gt:
        rows = [("ground truth, 1 worker", {"workers": 1, "render": False}),
                ("ground truth, 2 workers", {"workers": 2, "render": False}), *rows]
    base = {}
    print(f"default preset, {args.segments} segments x {args.frames} frames, 640x360 16 spp when rendered, "
          f"median of {args.repeats}, {os.cpu_count()} cores")
    for name, job in rows:
        wall, peak, growth = _run(args.repeats, segments=args.segments, frames=args.frames, **job)
        kind = "rendered" if job["render"] else "gt"
        base.setdefault(kind, wall)
        rss = ", ".join(f"{v:.0f}" for v in sorted(peak.values()))
        print(f"  {name:24s} {wall:7.2f} s  {frames / wall:6.2f} frames/s  speed-up x{base[kind] / wall:.2f}  "
              f"peak RSS per worker [{rss}] MiB  RSS growth first->last frame <= {growth:.1f} MiB", flush=True)


if __name__ == "__main__":
    main()

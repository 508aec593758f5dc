"""Rendering throughput of the full per-frame pipeline against a bare ``mi.render``.

    .venv/bin/python benchmarks/render.py [--scene crossroad --width 640 --height 360 --spp 16
                                           --threads 2 --runs 5 --look randomised --variant cuda_ad_rgb]

Builds the preset's first segment (seed 0) and drives it as ``simdata generate`` does
(``simdata.segment.segment_inputs`` and ``drive_segment``: the preset's frame rate, ego start and
speed, lane instances), then builds its rig, seeded world and loaded scene once, as ``simdata
generate`` does too (``segment_rig``, ``segment_renderer``; ``--width``, ``--height``, ``--spp`` and
``--max-depth`` are set on the preset as ``--set`` would). Then, over ``--runs`` frames (after one
warm-up frame that compiles the kernels), times

* **full**: per-frame update (cameras, vehicles, lamps) + RGB (batch sensor, six cameras) +
  pixel-centre seg + depth cast + sRGB + writing JPEG / PNG / 16-bit PNG for all six cameras;
* **bare**: ``mi.render(scene, seed, spp)`` of the same loaded scene (no update, no cast, no I/O);

Writing runs on ``SegmentRenderer.write_async``'s background thread (``--sync-write``: in line,
``SegmentRenderer.write``); a frame's time includes writing its own files.

and prints the medians, frames/s (full), the overhead ratio full / bare, and peak RSS.
Targets: >= 0.5 frames/s and overhead <= 1.25x at 640x360, 16 spp, 6 cameras, 2 threads.

``--look NAME`` (default ``randomised``) builds a second world of the same segment under that look
(``scenes/looks/NAME.toml``, sampled for the segment) and times its full frames side by side
with the plain ones (frame k under both, back to back), then prints the cost ratio look / plain
(limit 1.3x). ``--variant cuda_ad_rgb`` renders on a GPU (``--threads`` is then unused).
"""

from __future__ import annotations

import argparse
import resource
import statistics
import tempfile
import time
from pathlib import Path

import numpy as np

from simdata import config
from simdata.job import GenerateJob
from simdata.segment import drive_segment, segment_inputs, segment_renderer, segment_rig


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scene", default="crossroad")
    ap.add_argument("--width", type=int, default=640)
    ap.add_argument("--height", type=int, default=360)
    ap.add_argument("--spp", type=int, default=16)
    ap.add_argument("--max-depth", type=int, default=2, help="path length (default 2, as the default preset)")
    ap.add_argument("--runs", type=int, default=5)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--look", default="randomised",
                    help="a look of scenes/looks/ timed beside the plain one, frame by frame ('plain': plain only)")
    ap.add_argument("--variant", default=None,
                    help="Mitsuba variant (cuda_ad_rgb on a GPU; default: llvm_ad_rgb, else scalar_rgb)")
    ap.add_argument("--sync-write", action="store_true",
                    help="write in the frame's own thread (default: SegmentRenderer.write_async's "
                         "one background writer, flushed before the clock stops)")
    args = ap.parse_args()

    from simdata.render.renderer import frame_seed

    # the benchmark's size and samples, set on the preset as `simdata generate --set` would
    sets = {"rig.image_size": [args.width, args.height], "render.spp": args.spp,
            "render.max_depth": args.max_depth, "render.resolution_scale": 1.0}
    cfg = config.load_scene(args.scene, sets)
    looks = ["plain"] + ([args.look] if args.look != "plain" else [])
    renderers, t_setup = {}, {}
    with tempfile.TemporaryDirectory() as tmp:
        job = GenerateJob(scene=args.scene, out=Path(tmp), split="train", frames=args.runs + 1, segments=1, seed=0,
                          sets=sets)
        _, seed, params, _ = segment_inputs(job, cfg, 0)
        net, roadmap, frames = drive_segment(job, cfg, params, seed, 0, Path(tmp))
        rig = segment_rig(job, cfg, seed)
        for name in looks:
            t = time.perf_counter()
            try:
                renderers[name] = segment_renderer(job, cfg, net, roadmap, rig, seed, look=config.load_look(name),
                                                   threads=args.threads, variant=args.variant)
            except (ImportError, RuntimeError, ValueError) as exc:  # e.g. cuda_ad_rgb without a GPU
                if args.variant is None:
                    raise
                raise SystemExit(f"benchmarks/render.py: --variant {args.variant}: "
                                 f"{str(exc).splitlines()[0]}") from None
            t_setup[name] = time.perf_counter() - t
    r = renderers["plain"].renderer
    mi = r.mi
    n = min(args.runs, len(frames) - 1)
    out = Path(tempfile.mkdtemp(prefix="hgeo-render-bench-"))

    def full(sr, ego):
        sr.flush()  # the previous frame's files must be out before this frame counts as done
        images = sr.render_frame(ego)  # update + RGB + seg/depth cast + post (sRGB, the look's camera effects)
        if args.sync_write:
            sr.write(out, ego.timestamp, images)
        else:
            sr.write_async(out, ego.timestamp, images)

    def bare(ego):
        np.asarray(mi.render(r.scene, seed=frame_seed(ego.timestamp), spp=args.spp))

    for name in looks:  # warm-up: compile the kernels
        full(renderers[name], frames[0])
        renderers[name].flush()
    bare(frames[0])
    t_bare = []
    for k in range(n):
        t = time.perf_counter()
        bare(frames[1 + k])
        t_bare.append(time.perf_counter() - t)
    t_full = {name: [] for name in looks}
    for k in range(n):  # side by side: frame k under every look, back to back
        for name in looks:
            t = time.perf_counter()
            full(renderers[name], frames[1 + k])
            renderers[name].flush()
            t_full[name].append(time.perf_counter() - t)
    for sr in renderers.values():
        sr.close()
    med = {name: statistics.median(v) for name, v in t_full.items()}
    m_bare = statistics.median(t_bare)
    rss_mb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(f"variant            {r.variant}")
    print(f"setup              {args.scene}, {args.width}x{args.height} x {len(r.rig.cameras)} cameras, {args.spp} spp, "
          f"max_depth {args.max_depth}, {args.threads if r.variant.startswith('llvm') else '-'} threads, {n} runs")
    for name in looks:
        w = renderers[name].world
        print(f"[{name}] scene       {len(w.parts)} meshes, {sum(len(p.faces) for p in w.parts)} triangles; "
              f"world build + scene load {t_setup[name]:.2f} s (once per segment)")
        print(f"[{name}] full frame  {med[name]:.3f} s median  ({', '.join(f'{x:.2f}' for x in t_full[name])}); "
              f"{1.0 / med[name]:.2f} frames/s")
    print(f"bare mi.render     {m_bare:.3f} s median (plain)  ({', '.join(f'{x:.2f}' for x in t_bare)})")
    print(f"overhead full/bare {med['plain'] / m_bare:.2f}x (plain; target <= 1.25x)")
    if len(looks) > 1:
        print(f"cost ratio         {args.look} / plain = {med[args.look] / med['plain']:.2f}x  (limit 1.3x)")
    print(f"writing            {'synchronous' if args.sync_write else 'one background thread (write_async)'}")
    print(f"peak RSS           {rss_mb:.0f} MiB")


if __name__ == "__main__":
    main()

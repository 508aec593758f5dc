"""Rendering speed: one frame of six cameras, batch sensor vs six separate renders.

    .venv/bin/python benchmarks/render.py [--width 640 --height 360 --spp 16 --max-depth 3 --frames 5]

Builds the ``crossroad`` preset's first segment (SUMO), drives it, and prints median seconds per
frame: RGB with one batch sensor, RGB with six separate sensors, the pixel-centre seg+depth ray
cast, the per-frame scene update (camera poses, vehicles, lamps), and the ratio; plus the variant.
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from pathlib import Path

import numpy as np

from simdata import config
from simdata.drive import drive
from simdata.network import build_network
from simdata.rig import Rig
from simdata.roadmap import extract_roadmap


def _median(fn, n):
    times = []
    for k in range(n):
        t = time.perf_counter()
        fn(k)
        times.append(time.perf_counter() - t)
    return statistics.median(times)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scene", default="crossroad")
    ap.add_argument("--width", type=int, default=640)
    ap.add_argument("--height", type=int, default=360)
    ap.add_argument("--spp", type=int, default=16)
    ap.add_argument("--max-depth", type=int, default=3)
    ap.add_argument("--frames", type=int, default=5)
    ap.add_argument("--threads", type=int, default=None)
    args = ap.parse_args()

    from simdata.render.renderer import Renderer, frame_seed
    from simdata.render.world import build_world

    cfg = config.load_scene(args.scene)
    params = config.sample_segment(cfg, np.random.default_rng(0))
    with tempfile.TemporaryDirectory() as tmp:
        net = build_network(params, Path(tmp))
        roadmap = extract_roadmap(net)
        frames = drive(net, seed=params.seed, n_frames=args.frames + 1, hz=2.0,
                       n_vehicles=params.traffic.vehicles, workdir=Path(tmp))
        t = time.perf_counter()
        world = build_world(net, roadmap)
        t_world = time.perf_counter() - t
    rig = Rig.nuscenes(args.width, args.height)
    kw = {"spp": args.spp, "max_depth": args.max_depth, "threads": args.threads}
    t = time.perf_counter()
    batch = Renderer(world, rig, layout="batch", **kw)
    t_load = time.perf_counter() - t
    separate = Renderer(world, rig, layout="separate", **kw)
    n = min(args.frames, len(frames) - 1)
    for r in (batch, separate):  # warm-up: compile the kernels
        r.update(frames[0])
        r.render_rgb(frame_seed(frames[0].timestamp))
        r.cast(frames[0])

    def rgb(r):
        def run(k):
            r.update(frames[1 + k])
            r.render_rgb(frame_seed(frames[1 + k].timestamp))
        return run

    t_batch = _median(rgb(batch), n)
    t_sep = _median(rgb(separate), n)
    t_cast = _median(lambda k: batch.cast(frames[1 + k]), n)
    t_update = _median(lambda k: batch.update(frames[1 + k]), n)
    t_full = _median(lambda k: batch.render(frames[1 + k]), n)
    print(f"variant            {batch.variant}")
    print(f"setup              {args.width}x{args.height} x 6 cameras, {args.spp} spp, max_depth {args.max_depth}, "
          f"{len(world.parts)} meshes, {sum(len(p.faces) for p in world.parts)} triangles, {n} frames")
    print(f"world build        {t_world:.3f} s (once per segment)")
    print(f"scene load         {t_load:.3f} s (once per segment)")
    print(f"rgb batch sensor   {t_batch:.3f} s/frame (median, includes the update)")
    print(f"rgb six renders    {t_sep:.3f} s/frame (median, includes the update)")
    print(f"ratio six/batch    {t_sep / t_batch:.2f}")
    print(f"seg+depth cast     {t_cast:.3f} s/frame")
    print(f"per-frame update   {t_update * 1000:.1f} ms/frame")
    print(f"full render()      {t_full:.3f} s/frame (update + rgb + cast + sRGB)")


if __name__ == "__main__":
    main()

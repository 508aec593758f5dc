"""One scene under six looks: the README's contact sheet (docs/figures/looks.png).

    .venv/bin/python benchmarks/looks_sheet.py [--out docs/figures/looks.png --scene crossroad
                                                --width 640 --height 360 --spp 16 --cam CAM_FRONT]

Builds the preset's first segment (seed 0), drives it and builds its world and renderer as
``simdata generate`` does (``simdata.segment.segment_inputs``, ``drive_segment``, ``segment_rig``,
``segment_renderer`` with the look in place of the preset's), and renders one camera of one frame under:
plain (the original look), randomised (``scenes/looks/randomised.toml`` as sampled for the
segment), randomised + overcast, randomised + wet at midday, randomised + thick haze, and the
held-out look (``scenes/looks/heldout.toml``: dusk, wet, vivid paints). Same network, traffic and
camera in every tile; the semantic labels are identical across looks (checked, printed).
"""

from __future__ import annotations

import argparse
import dataclasses
import tempfile
from pathlib import Path

import cv2
import numpy as np

from simdata import config
from simdata.config import Range
from simdata.files import atomic_write
from simdata.job import GenerateJob
from simdata.segment import drive_segment, segment_inputs, segment_renderer, segment_rig


def looks() -> list[tuple[str, object]]:
    """``[(label, AppearanceConfig)]`` of the sheet."""
    base = config.load_look("randomised")
    held = config.load_look("heldout")
    return [
        ("plain", config.load_look("plain")),
        ("randomised", base),
        ("randomised, overcast", dataclasses.replace(base, overcast=1.0, haze=Range(0.0, 0.0))),
        ("randomised, wet, midday", dataclasses.replace(base, wet=1.0, overcast=0.0, hour=Range(11.5, 12.5))),
        ("randomised, haze 0.012/m", dataclasses.replace(base, overcast=1.0, haze=Range(0.012, 0.012))),
        ("held-out: dusk, wet, vivid", held),
    ]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="docs/figures/looks.png")
    ap.add_argument("--scene", default="crossroad")
    ap.add_argument("--width", type=int, default=640)
    ap.add_argument("--height", type=int, default=360)
    ap.add_argument("--spp", type=int, default=16)
    ap.add_argument("--cam", default="CAM_FRONT")
    ap.add_argument("--frame", type=int, default=2)
    args = ap.parse_args()

    # the sheet's size and samples, set on the preset as `simdata generate --set` would
    sets = {"rig.image_size": [args.width, args.height], "render.spp": args.spp, "render.max_depth": 2,
            "render.resolution_scale": 1.0}
    cfg = config.load_scene(args.scene, sets)
    tiles, labels = [], None
    with tempfile.TemporaryDirectory() as tmp:
        job = GenerateJob(scene=args.scene, out=Path(tmp), split="train", frames=args.frame + 1, segments=1, seed=0,
                          sets=sets)
        _, seed, params, _ = segment_inputs(job, cfg, 0)
        net, roadmap, frames = drive_segment(job, cfg, params, seed, 0, Path(tmp))
        rig = segment_rig(job, cfg, seed)
        ego = frames[min(args.frame, len(frames) - 1)]
        for title, app in looks():
            renderer = segment_renderer(job, cfg, net, roadmap, rig, seed, look=app, threads=2)
            images = renderer.render_frame(ego)
            im = images[args.cam]
            # the labels of the shared static world are the same under every look; vehicles differ in shape
            static = ~np.isin(im.semantic, [9])
            if labels is not None:
                same = float((im.semantic[static & labels[1]] == labels[0][static & labels[1]]).mean())
                print(f"{title:28s} labels equal to plain on {same:.4f} of the non-vehicle pixels")
            else:
                labels = (im.semantic, static)
            tile = np.ascontiguousarray(im.rgb[..., ::-1])
            cv2.rectangle(tile, (0, 0), (12 + 11 * len(title), 26), (0, 0, 0), -1)
            cv2.putText(tile, title, (6, 19), cv2.FONT_HERSHEY_SIMPLEX, 0.55, (255, 255, 255), 1, cv2.LINE_AA)
            tiles.append(tile)
    rows = [np.hstack(tiles[k:k + 3]) for k in (0, 3)]
    sheet = np.vstack(rows)
    buf = cv2.imencode(".png", sheet)[1]
    atomic_write(Path(args.out), buf.tobytes())
    print(f"wrote {args.out} ({sheet.shape[1]}x{sheet.shape[0]})")


if __name__ == "__main__":
    main()

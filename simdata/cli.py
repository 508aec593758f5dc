"""The `simdata` command: generate, validate and preview synthetic OpenLane-V2 data.

    simdata generate SCENE --out DIR --frames N --segments S --seed K --split train|val|test [--no-render]
    simdata validate DIR
    simdata preview DIR [--frame TOKEN] --out PNG

SCENE is a preset name from scenes/ (``default``, ``tiny``, ``crossroad``, ...) or a path to a .toml.
Errors are one clear line on stderr and exit status 2 (validate: 1 when the data has problems).
"""

from __future__ import annotations

import argparse
import sys
import warnings
from pathlib import Path


def _cmd_generate(args) -> int:
    from simdata.generate import GenerateJob, generate

    job = GenerateJob(scene=args.scene, out=Path(args.out), split=args.split,
                      frames=args.frames, segments=args.segments, seed=args.seed, workers=args.workers,
                      render=not args.no_render, subset=args.subset, resume=args.resume,
                      backend=args.backend, ray_address=args.ray_address)
    with warnings.catch_warnings():
        warnings.simplefilter("always")
        warnings.formatwarning = lambda msg, *a, **k: f"simdata: warning: {msg}\n"
        segments = generate(job, progress=not args.quiet)
    frames = sum(len(v) for v in segments.values())
    print(f"wrote {len(segments)} segments, {frames} frames to {job.out}/{job.split}")
    return 0


def _cmd_validate(args) -> int:
    from simdata.validate import validate

    rep = validate(Path(args.dir))
    if rep.ok:
        print(f"{args.dir}: {rep.frames} frames, no problems")
        return 0
    for line in rep.problems[: args.max_problems]:
        print(line)
    more = len(rep.problems) - args.max_problems
    if more > 0:
        print(f"... and {more} more")
    print(f"{args.dir}: {len(rep.problems)} problems in {rep.frames} frames", file=sys.stderr)
    return 1


def _cmd_preview(args) -> int:
    from simdata.preview import preview

    out = preview(Path(args.dir), Path(args.out), token=args.frame)
    print(f"wrote {out}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="simdata", description=__doc__.split("\n")[0])
    sub = parser.add_subparsers(dest="command", required=True)

    g = sub.add_parser("generate", help="generate segments of OpenLane-V2 frames from a scene preset")
    g.add_argument("scene", help="preset name (scenes/<name>.toml) or path to a .toml")
    g.add_argument("--out", required=True, help="output root (OpenLane-V2 data folder)")
    g.add_argument("--frames", type=int, default=None,
                   help="frames per segment, at the preset's rate (default: the preset's frames.count)")
    g.add_argument("--segments", type=int, default=1, help="segments to generate (default 1)")
    g.add_argument("--seed", type=int, default=0, help="run seed (default 0)")
    g.add_argument("--split", default="train", choices=("train", "val", "test"))
    g.add_argument("--workers", type=int, default=1, help="worker processes; output is identical for any count")
    g.add_argument("--backend", default="process", choices=("process", "ray"),
                   help="process: --workers local processes; ray: one Ray task per segment")
    g.add_argument("--ray-address", default=None,
                   help="Ray cluster to join (auto, ray://host:port); default: start a local Ray. "
                        "--out must then be on a file system every node shares")
    g.add_argument("--subset", default="subset_B", help="subset name in data_dict_<subset>*.json/pkl")
    g.add_argument("--no-render", action="store_true", help="ground truth and calibration only, no images")
    g.add_argument("--resume", action="store_true",
                   help="keep finished segments of an interrupted run made from the same inputs")
    g.add_argument("--quiet", action="store_true", help="no progress bar")
    g.set_defaults(func=_cmd_generate)

    v = sub.add_parser("validate", help="check a data folder; exit 1 with a list of problems")
    v.add_argument("dir")
    v.add_argument("--max-problems", type=int, default=50)
    v.set_defaults(func=_cmd_validate)

    p = sub.add_parser("preview", help="BEV + front-camera plot of one frame's ground truth")
    p.add_argument("dir")
    p.add_argument("--frame", default=None, help="timestamp or split/segment/timestamp (default: first)")
    p.add_argument("--out", required=True, help="PNG to write")
    p.set_defaults(func=_cmd_preview)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
    except KeyboardInterrupt:
        print("simdata: interrupted; finished segments are kept and unfinished ones removed "
              "(rerun with --resume to reuse the finished ones)", file=sys.stderr)
        return 130
    except (ValueError, RuntimeError, OSError) as exc:
        print(f"simdata: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    raise SystemExit(main())

"""The `simdata` command: generate, collect, validate, inspect and preview synthetic OpenLane-V2 data.

    simdata generate SCENE --out DIR --frames N --segments S --seed K --split train|val|test [--no-render]
                     [--set KEY=VALUE ...] [--workers W | --ray [ADDRESS]] [--resume | --overwrite]
                     [--only-segment I]
    simdata check SCENE [SCENE ...]
    simdata collect DIR
    simdata validate DIR
    simdata stats DIR [--out PNG]
    simdata preview DIR [--frame TOKEN] [--sheet] --out PNG

SCENE is a preset name from scenes/ (``default``, ``tiny``, ``crossroad``, ...) or a path to a .toml;
every preset renders the cameras unless ``--no-render`` is given. ``--set road.lanes=2`` (repeatable)
overrides a key of the preset (the value is TOML: ``2``, ``[1, 3]``, ``"sumo"``, ``true``), checked
like the file's own keys.
Errors are one clear line on stderr that names the file, key or argument, and exit status 2, never
a traceback (validate: 1 when the data has problems; generate: 1 when some segments failed, the
others being written).
"""

from __future__ import annotations

import argparse
import sys
import warnings
from pathlib import Path

#: ``--ray`` given without an address: start a local Ray instance
LOCAL_RAY = "local"


def _preset_subset(scene: str, sets: dict) -> str:
    """The subset whose rig the preset's ``[rig] cameras`` names (subset_B for nuscenes, the default)."""
    from simdata.config import load_scene
    from simdata.rig import RIG_SUBSETS

    return RIG_SUBSETS[load_scene(scene, sets).rig.cameras]


def _cmd_generate(args) -> int:
    from simdata.generate import GenerateJob, generate
    from simdata.signals import sigterm_interrupts
    from simdata.tomlconfig import parse_assignments

    sets = parse_assignments(args.set)
    ray_address = None if args.ray in (None, LOCAL_RAY) else args.ray
    subset = args.subset if args.subset is not None else _preset_subset(args.scene, sets)
    job = GenerateJob(scene=args.scene, out=Path(args.out), split=args.split,
                      frames=args.frames, segments=args.segments, seed=args.seed, workers=args.workers,
                      render=not args.no_render, subset=subset, resume=args.resume,
                      backend="ray" if args.ray is not None else "process", ray_address=ray_address,
                      only_segment=args.only_segment, overwrite=args.overwrite, sets=sets)
    with warnings.catch_warnings(), sigterm_interrupts():
        warnings.simplefilter("always")
        warnings.formatwarning = lambda msg, *a, **k: f"simdata: warning: {msg}\n"
        summary = generate(job, progress=not args.quiet, raise_on_failure=False)
    frames = sum(len(v) for v in summary.segments.values())
    print(f"{job.out}/{job.split}: {len(summary.segments)} segments, {frames} frames; this run: {summary.line()}")
    if summary.failures:
        ids = ", ".join(f"{f.segment_id} (seed {f.seed})" for f in summary.failures)
        print(f"simdata: {len(summary.failures)} segments failed: {ids}", file=sys.stderr)
        return 1
    return 0


def _cmd_check(args) -> int:
    from simdata.config import load_scene

    for scene in args.scenes:
        cfg = load_scene(scene)  # a ConfigError is the one-line error of main
        print(f"{scene}: ok ({cfg.name}, {cfg.family})")
    return 0


def _cmd_collect(args) -> int:
    from simdata.collect import collect

    for split, segments in collect(Path(args.dir)).items():
        frames = sum(len(v) for v in segments.values())
        print(f"{args.dir}/{split}: {len(segments)} segments, {frames} frames collected")
    return 0


def _cmd_stats(args) -> int:
    from simdata.stats import dataset_stats, format_stats, plot_stats

    stats = dataset_stats(Path(args.dir))
    print(format_stats(stats))
    out = plot_stats(stats, Path(args.out) if args.out else Path(args.dir) / "stats.png")
    print(f"wrote {out}")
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
    from simdata.preview import contact_sheet, preview

    draw = contact_sheet if args.sheet else preview
    out = draw(Path(args.dir), Path(args.out), token=args.frame)
    print(f"wrote {out}")
    return 0


class _Parser(argparse.ArgumentParser):
    """argparse with one-line usage errors (``simdata generate: error: ... (see --help)``)."""

    def error(self, message: str):
        print(f"{self.prog}: error: {message} (see {self.prog} --help)", file=sys.stderr)
        raise SystemExit(2)


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="simdata", description=__doc__.split("\n")[0])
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
    g.add_argument("--ray", nargs="?", const=LOCAL_RAY, default=None, metavar="ADDRESS",
                   help="run one Ray task per segment instead of local processes: bare --ray starts a "
                        "local Ray instance; ADDRESS joins a cluster (auto, host:port, ray://host:port), "
                        "and --out must then be on a file system every node shares")
    g.add_argument("--only-segment", type=int, default=None, metavar="I",
                   help="build segment I alone (to reproduce a failure); other recorded segments are kept")
    g.add_argument("--subset", default=None,
                   help="subset name in data_dict_<subset>*.json/pkl; subset_A renders the seven Argoverse 2 "
                        "ring cameras, subset_B the six nuScenes ones, any other name the preset's [rig] cameras "
                        "(default: the subset of the preset's [rig] cameras, subset_B for nuscenes)")
    g.add_argument("--no-render", action="store_true", help="ground truth and calibration only, no images")
    g.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="override a key of the preset, the value written as TOML (road.lanes=2, "
                        "road.lane_width=[3.0, 3.5], annotation.lane_instances=\"sumo\"); repeatable")
    g.add_argument("--resume", action="store_true",
                   help="keep finished segments of an interrupted run made from the same inputs")
    g.add_argument("--overwrite", action="store_true",
                   help="replace a split made from another preset or seed, removing from the split's folder "
                        "what this run does not make (refused otherwise)")
    g.add_argument("--quiet", action="store_true", help="no progress bar")
    g.set_defaults(func=_cmd_generate)

    k = sub.add_parser("check", help="read scene presets with the scene reader; the first bad key is the error")
    k.add_argument("scenes", nargs="+", help="preset names or .toml paths")
    k.set_defaults(func=_cmd_check)

    c = sub.add_parser("collect", help="rebuild data_dict and the .pkl collections from manifest.json")
    c.add_argument("dir")
    c.set_defaults(func=_cmd_collect)

    s = sub.add_parser("stats", help="counts and distributions of a dataset, printed and plotted")
    s.add_argument("dir")
    s.add_argument("--out", default=None, help="PNG of the distributions (default: DIR/stats.png)")
    s.set_defaults(func=_cmd_stats)

    v = sub.add_parser("validate", help="check a data folder; exit 1 with a list of problems")
    v.add_argument("dir")
    v.add_argument("--max-problems", type=int, default=50)
    v.set_defaults(func=_cmd_validate)

    p = sub.add_parser("preview", help="BEV + front-camera plot of one frame's ground truth")
    p.add_argument("dir")
    p.add_argument("--frame", default=None, help="timestamp or split/segment/timestamp (default: first)")
    p.add_argument("--out", required=True, help="PNG to write")
    p.add_argument("--sheet", action="store_true",
                   help="contact sheet of a rendered frame: six RGB images with GT, their semantics, the BEV raster")
    p.set_defaults(func=_cmd_preview)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
    except KeyboardInterrupt as exc:
        from simdata.signals import Terminated

        term = isinstance(exc, Terminated)
        print(f"simdata: {'terminated (SIGTERM)' if term else 'interrupted'}; finished segments are kept and "
              "unfinished ones removed (rerun with --resume to reuse the finished ones)", file=sys.stderr)
        return 143 if term else 130
    except (ValueError, RuntimeError, OSError) as exc:
        print(f"simdata: error: {_one_line(exc)}", file=sys.stderr)
        return 2
    except Exception as exc:  # noqa: BLE001 - a bug or an unforeseen input: still one line, no traceback
        print(f"simdata: error: {args.command}: {type(exc).__name__}: {_one_line(exc)} (unexpected; "
              "please report it with the command line)", file=sys.stderr)
        return 2


def _one_line(exc: BaseException) -> str:
    """The message of ``exc`` on one line (a tool's multi-line stderr is joined with ' | ')."""
    return " | ".join(line.strip() for line in str(exc).splitlines() if line.strip()) or type(exc).__name__


if __name__ == "__main__":
    raise SystemExit(main())

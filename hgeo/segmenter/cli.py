"""``hgeo segmenter train|eval``: train the perspective segmenter and score it.

    hgeo segmenter train --data DIR --out SEG [--config CFG] [--steps N]
    hgeo segmenter eval  --ckpt SEG/last.pt --data DIR [--split val] [--out DIR]

Errors a user can cause are one line on stderr (``hgeo segmenter train: ...``) and exit status 2.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from hgeo.cli_errors import fail, positive_int


def _fail(command: str, message) -> int:
    """`hgeo segmenter COMMAND: message` as one line on stderr; the exit status 2."""
    return fail(f"hgeo segmenter {command}", message)


def add_segmenter(sub) -> argparse.ArgumentParser:
    """Register ``hgeo segmenter`` (with ``train`` and ``eval``) on an argparse subparsers object."""
    p = sub.add_parser("segmenter", help="train / score the perspective road-structure segmenter (learned prior)")
    cmds = p.add_subparsers(dest="segmenter_command", required=True)
    t = cmds.add_parser("train", help="train on the rendered semantic/ labels of DIR's train split")
    t.add_argument("--data", required=True, type=Path, help="dataset folder (rendered, with manifest.json)")
    t.add_argument("--out", required=True, type=Path, help="output folder (last.pt, log.jsonl, train.json)")
    t.add_argument("--config", type=Path, help="segmenter TOML (configs/segmenter.toml; default: its defaults)")
    t.add_argument("--steps", type=positive_int, help="override train.steps")
    t.set_defaults(func=run_train)
    e = cmds.add_parser("eval", help="per-class IoU on a split, and a PNG of image / prediction / label")
    e.add_argument("--ckpt", required=True, type=Path, help="segmenter checkpoint (SEG/last.pt)")
    e.add_argument("--data", required=True, type=Path, help="dataset folder with semantic/ labels")
    e.add_argument("--split", default="val", help="split to score (default val)")
    e.add_argument("--out", type=Path, help="folder for seg_eval.json and seg_eval.png (default: the checkpoint's)")
    e.set_defaults(func=run_eval)
    for q in (p, t, e):
        q.error = lambda message, q=q: q.exit(2, f"{q.prog}: {message} (see {q.prog} --help)\n")
    return p


def run_train(args) -> int:
    from hgeo.config import ConfigError
    from hgeo.segmenter.config import SegmenterConfig
    from hgeo.segmenter.train import train

    try:
        cfg = SegmenterConfig.load(args.config) if args.config else SegmenterConfig()
        if args.steps is not None:
            cfg = cfg.replace_train(steps=args.steps)
        summary = train(cfg, args.data, args.out)
    except (ConfigError, ValueError, OSError) as e:
        return _fail("train", e)
    except KeyboardInterrupt:
        return _fail("train", "interrupted")
    print(f"hgeo segmenter train: {summary['steps']} steps on {summary['images']} images in "
          f"{summary['seconds']:.1f} s -> {args.out / 'last.pt'}")
    return 0


def run_eval(args) -> int:
    from hgeo.dataformat import atomic_write
    from hgeo.segmenter.evaluate import evaluate

    out = args.out or args.ckpt.parent
    try:
        res = evaluate(args.ckpt, args.data, args.split, png=out / "seg_eval.png")
        atomic_write(out / "seg_eval.json", (json.dumps(res, indent=1) + "\n").encode())
    except (ValueError, OSError) as e:
        return _fail("eval", e)
    print(f"hgeo segmenter eval: {args.ckpt} on {args.split} ({res['images']} images, "
          f"{res['ms_per_image']:.1f} ms/image)")
    for c, v in res["iou"].items():
        print(f"  {c:14s} IoU {'-' if v is None else f'{v:.3f}'}")
    miou = res["miou"]
    print(f"  {'mean':14s} IoU {'-' if miou is None else f'{miou:.3f}'}")
    print(f"wrote {out / 'seg_eval.json'}, {out / 'seg_eval.png'}")
    return 0


__all__ = ["add_segmenter", "run_eval", "run_train"]

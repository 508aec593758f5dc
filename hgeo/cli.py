"""`hgeo` command line. One function per subcommand; add new ones to `SUBCOMMANDS`."""

from __future__ import annotations

import argparse
import json
import os
import sys

BENCHMARKS = ('centerline', 'lanesegment', 'vectormap')


def _table(metrics: dict, title: str) -> str:
    width = max(len(k) for k in metrics)
    lines = [title, '-' * (width + 12)]
    lines += [f'{k:<{width}}  {v:>9.4f}' for k, v in metrics.items()]
    return '\n'.join(lines)


def add_score(sub) -> None:
    p = sub.add_parser('score', help='score a submission against OpenLane-V2 GT')
    p.add_argument('--gt', required=True, help='collected GT .pkl or dataset directory')
    p.add_argument('--pred', required=True, help='submission .pkl')
    p.add_argument('--benchmark', choices=BENCHMARKS, default='centerline')
    p.add_argument('--point-interval', type=int, default=20,
                   help='centerline subsampling when --gt is a directory (default 20, as val/test)')
    p.add_argument('--split', default='auto',
                   help="GT split to score: a name (val, train, test), 'all', or 'auto' (default): "
                        'the split all submission tokens share, every split when they are mixed')
    p.add_argument('--out', help='write the metrics as JSON here')
    p.set_defaults(func=score)


def score(args) -> int:
    from hgeo.metrics import (
        GroundTruthError,
        SubmissionError,
        evaluate_centerline,
        evaluate_lanesegment,
        evaluate_vectormap,
    )

    split = None if args.split == 'all' else args.split
    try:
        if args.benchmark == 'centerline':
            metrics = evaluate_centerline(args.gt, args.pred, point_interval=args.point_interval, split=split,
                                          progress=True)
        elif args.benchmark == 'lanesegment':
            metrics = evaluate_lanesegment(args.gt, args.pred, split=split, progress=True)
        else:
            metrics = evaluate_vectormap(args.gt, args.pred, split=split, progress=True)
    except SubmissionError as e:
        print(f'hgeo score: malformed submission: {e}', file=sys.stderr)
        return 2
    except GroundTruthError as e:
        print(f'hgeo score: {e}', file=sys.stderr)
        return 2
    print(_table(metrics, f'OpenLane-V2 {args.benchmark}'))
    if args.out:
        try:
            tmp = f'{args.out}.tmp'
            with open(tmp, 'w') as f:
                json.dump(metrics, f, indent=2)
            os.replace(tmp, args.out)  # atomic: a reader never sees half a file
        except OSError as e:
            print(f'hgeo score: cannot write {args.out}: {e}', file=sys.stderr)
            return 2
    return 0


def _fail(command: str, message) -> int:
    print(f'hgeo {command}: {message}', file=sys.stderr)
    return 2


def add_train(sub) -> None:
    p = sub.add_parser('train', help='train HGeo-TopoMap on a simdata/OpenLane-V2 dataset')
    p.add_argument('--config', help='run config TOML (configs/tiny.toml, configs/base.toml); '
                                    'with --resume it defaults to the checkpoint\'s')
    p.add_argument('--data', required=True, help='dataset root (the OpenLane-V2 DATA folder)')
    p.add_argument('--out', required=True, help='run directory (last.pt, metrics.jsonl, config.json)')
    p.add_argument('--resume', action='store_true', help='continue exactly from RUN/last.pt')
    p.add_argument('--steps', type=int, help='override train.steps')
    p.add_argument('--no-progress', action='store_true', help='no tqdm bar')
    p.set_defaults(func=train)


def train(args) -> int:
    from hgeo.config import Config, ConfigError
    from hgeo.train.loop import TrainingError
    from hgeo.train.loop import train as run

    try:
        if args.config:
            cfg = Config.load(args.config)
        elif args.resume:
            from hgeo.train.checkpoint import load_checkpoint
            ckpt = os.path.join(args.out, 'last.pt')
            if not os.path.exists(ckpt):
                return _fail('train', f'--resume: no checkpoint at {ckpt}')
            cfg = Config.from_flat(load_checkpoint(ckpt)['config'], f'{ckpt} config')
        else:
            return _fail('train', '--config is required (unless --resume)')
        if args.steps is not None:
            cfg = cfg.replace_train(steps=args.steps)
        if not os.path.isdir(args.data):
            return _fail('train', f'--data: no such directory {args.data}')
        result = run(cfg, args.data, args.out, resume=args.resume, progress=not args.no_progress)
    except (ConfigError, TrainingError) as e:
        return _fail('train', e)
    if int(os.environ.get('RANK', '0')) == 0:  # one line per run under torchrun, not one per rank
        print(f'hgeo train: step {result["step"]}, loss {result["loss"]:.4f}, '
              f'{result["seconds"]:.1f} s -> {result["checkpoint"]}')
    return 0


def add_eval(sub) -> None:
    p = sub.add_parser('eval', help='score a checkpoint on a split (OpenLane-V2 centerline metrics)')
    p.add_argument('--ckpt', required=True, help='checkpoint (RUN/last.pt)')
    p.add_argument('--data', required=True, help='dataset root')
    p.add_argument('--split', default='val')
    p.add_argument('--drop-cams', default='', help='comma-separated cameras whose images are zeroed, '
                                                  'e.g. CAM_BACK_LEFT,CAM_BACK_RIGHT')
    p.add_argument('--score-threshold', type=float, default=0.0, help='drop predictions below this confidence')
    p.add_argument('--point-interval', type=int, default=20,
                   help='GT centerline subsampling of full-resolution collections (default 20: 11 points)')
    p.add_argument('--batch-size', type=int, default=1)
    p.add_argument('--out', help='metrics JSON (the submission .pkl is written next to it)')
    p.set_defaults(func=eval_)


def eval_(args) -> int:
    from hgeo.config import ConfigError
    from hgeo.train.evaluate import EvaluationError, evaluate

    try:
        metrics = evaluate(args.ckpt, args.data, split=args.split, drop_cams=args.drop_cams, out=args.out,
                           batch_size=args.batch_size, score_threshold=args.score_threshold,
                           point_interval=args.point_interval)
    except (EvaluationError, ConfigError, OSError) as e:
        return _fail('eval', e)
    scores = {k: v for k, v in metrics.items() if isinstance(v, float)}
    title = f'OpenLane-V2 centerline, {args.split} ({metrics["frames"]} frames, step {metrics["step"]})'
    if metrics['drop_cams']:
        title += f', dropped {",".join(metrics["drop_cams"])}'
    print(_table(scores, title))
    return 0


def add_summary(sub) -> None:
    p = sub.add_parser('summary', help='print a config and the model\'s parameter counts')
    p.add_argument('--config', required=True)
    p.set_defaults(func=summary)


def summary(args) -> int:
    from hgeo.config import Config, ConfigError

    try:
        cfg = Config.load(args.config)
    except ConfigError as e:
        return _fail('summary', e)
    from hgeo.models import TopoModel
    from hgeo.models.summary import parameter_counts

    print(f'config {args.config}')
    for k, v in cfg.flat().items():
        print(f'  {k} = {v!r}')
    counts = parameter_counts(TopoModel(cfg.model))
    width = max(len(k) for k in counts)
    print('parameters')
    for k, v in counts.items():
        print(f'  {k:<{width}}  {v:>12,}')
    return 0


def add_prior(sub) -> None:
    try:
        from hgeo.prior_cli import add_prior as add
        from hgeo.prior_cli import run_prior
    except ImportError as e:
        reason = str(e)
        p = sub.add_parser('prior', help='precompute road-structure priors (unavailable)')
        p.set_defaults(func=lambda args: _fail('prior', f'unavailable: {reason}'))
        return
    parser = add(sub)
    parser = parser if parser is not None else sub.choices.get('prior')
    if parser is not None and parser.get_default('func') is None:
        parser.set_defaults(func=run_prior)


SUBCOMMANDS = (add_score, add_train, add_eval, add_summary, add_prior)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog='hgeo', description='HGeo-TopoMap tools')
    sub = parser.add_subparsers(dest='command', required=True)
    for add in SUBCOMMANDS:
        add(sub)
    return parser


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    return args.func(args)


if __name__ == '__main__':
    raise SystemExit(main())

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


SUBCOMMANDS = (add_score,)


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

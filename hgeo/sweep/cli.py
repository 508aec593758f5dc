"""`hgeo sweep prepare|run|plot`.

    hgeo sweep prepare --sweep traffic_density [--out DATA] [--workers W]
    hgeo sweep run     --sweep traffic_density [--data DATA] [--out OUT] [--ckpt [NAME=]PATH ...] [--oracle]
    hgeo sweep plot    --sweep traffic_density [--out OUT]

`--sweep` is a name under configs/sweeps/ or a TOML path. DATA defaults to `sweeps/<name>/data`,
OUT to `sweeps/<name>/results`. User errors are one line, exit status 2.
"""

from __future__ import annotations

import json
from pathlib import Path

from hgeo.cli_errors import fail, positive_int


def _fail(command: str, message) -> int:
    return fail(f'hgeo sweep {command}', message)


def _default(sweep, name: str) -> Path:
    return Path('sweeps') / sweep.name / name


def add_sweep(sub) -> None:
    p = sub.add_parser('sweep', help='metrics as a function of one scene factor: one held-out set per value')
    cmds = p.add_subparsers(dest='sweep_command', required=True)

    q = cmds.add_parser('prepare', help='generate one val set per factor value through simdata')
    q.add_argument('--sweep', required=True, help='sweep name (configs/sweeps/NAME.toml) or file')
    q.add_argument('--out', help='data folder (default sweeps/<name>/data)')
    q.add_argument('--workers', type=positive_int, help='simdata generate --workers (default: the sweep\'s)')
    q.set_defaults(func=prepare_cmd)

    q = cmds.add_parser('run', help='score checkpoints (and the oracle) on every set; finished scores are reused')
    q.add_argument('--sweep', required=True, help='sweep name (configs/sweeps/NAME.toml) or file')
    q.add_argument('--data', help='prepared sets (default sweeps/<name>/data)')
    q.add_argument('--out', help='scores, JSON and PNG (default sweeps/<name>/results)')
    q.add_argument('--ckpt', action='append', default=[], metavar='[NAME=]PATH',
                   help='a checkpoint to score (repeatable); NAME labels its curve (default: its run folder)')
    q.add_argument('--oracle', action='store_true', help='also score the oracle (the ground truth as a submission)')
    q.set_defaults(func=run_cmd)

    q = cmds.add_parser('plot', help='draw OUT/<name>.png again from OUT/<name>.json')
    q.add_argument('--sweep', required=True, help='sweep name (configs/sweeps/NAME.toml) or file')
    q.add_argument('--out', help='results folder (default sweeps/<name>/results)')
    q.set_defaults(func=plot_cmd)


def prepare_cmd(args) -> int:
    from hgeo.sweep.prepare import prepare
    from hgeo.sweep.sweepfile import SweepError, load_sweep

    try:
        sweep = load_sweep(args.sweep)
        out = Path(args.out) if args.out else _default(sweep, 'data')
        summary = prepare(sweep, out, args.workers, echo=print, progress=True)
    except (SweepError, ValueError, OSError) as e:
        return _fail('prepare', e)
    shared = 'the same networks' if summary['same_networks'] else 'networks that differ (the factor changes the road)'
    print(f'hgeo sweep prepare: {sweep.name}: {len(summary["sets"])} sets, the same segment seeds, {shared} -> {out}')
    return 0


def run_cmd(args) -> int:
    from hgeo.sweep.run import predictors, run_sweep
    from hgeo.sweep.sweepfile import SweepError, load_sweep
    from hgeo.train.evaluate import EvaluationError

    try:
        sweep = load_sweep(args.sweep)
        preds = predictors(args.ckpt, args.oracle)
        data = Path(args.data) if args.data else _default(sweep, 'data')
        out = Path(args.out) if args.out else _default(sweep, 'results')
        rep = run_sweep(sweep, data, out, preds, echo=print, progress=True)
    except (SweepError, EvaluationError, ValueError, OSError) as e:
        return _fail('run', e)
    except KeyboardInterrupt:
        return _fail('run', 'interrupted: run it again to resume (finished scores are kept)')
    c = rep['counts']
    print(f'hgeo sweep run: {sweep.name}: {c["scored"]} scored, {c["reused"]} reused -> '
          f'{out / (sweep.name + ".json")}, {out / (sweep.name + ".png")}')
    return 0


def plot_cmd(args) -> int:
    from hgeo.sweep.plot import figure
    from hgeo.sweep.sweepfile import SweepError, load_sweep

    try:
        sweep = load_sweep(args.sweep)
        out = Path(args.out) if args.out else _default(sweep, 'results')
        path = out / f'{sweep.name}.json'
        if not path.exists():
            return _fail('plot', f'{path}: no sweep results: run hgeo sweep run --sweep {args.sweep} first')
        figure(json.loads(path.read_text()), out / f'{sweep.name}.png')
    except (SweepError, ValueError, OSError) as e:
        return _fail('plot', e)
    print(f'hgeo sweep plot: -> {out / (sweep.name + ".png")}')
    return 0

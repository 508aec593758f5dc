"""`hgeo experiment prepare|run|report|check|references`.

    hgeo experiment prepare --protocol cpu [--out DATA] [--workers W] [--pretraining-only]
    hgeo experiment run     --protocol cpu --table core [--data DATA] [--runs RUNS] [--seeds N] [--rows a,b] [--workers W]
    hgeo experiment run     --protocol cpu --table pretraining [--shifts a,b] [--frames 10,30] [--freeze none]
                            [--pretrained 'DIR/seed{seed}/last.pt'] [--data DATA] [--runs RUNS] [--seeds N] [--workers W]
    hgeo experiment report  --protocol cpu --table core [--runs RUNS] [--results DIR]
    hgeo experiment check   --protocol cpu --table core --against docs/results/core.json [--runs RUNS] [--rows a,b]
    hgeo experiment references --protocol cpu [--data DATA] [--split val|ood] [--const-frames K] [--max-shift M]

`--protocol` is a name under configs/experiments/ or a TOML path. DATA defaults to
`experiments/<protocol>/data`, RUNS to `experiments/<protocol>/runs`, RESULTS to
`experiments/<protocol>/results`. `run` exits 1 when a run failed (after the others finished),
`check` exits 1 when a value moved outside its stored interval; user errors are one line, exit 2.
`references` scores the constant and the nearest-prior predictors (`hgeo.experiment.references`) on
a prepared split into `DATA/references/<split>.json`, reused while its inputs are unchanged.
`--table pretraining` is the protocol's `[experiment.pretraining]` (`hgeo.experiment.pretraining`):
pretraining, then fine-tuning against scratch on each target; `prepare` writes the targets into
`DATA/shifts/` (with `--pretraining-only`, only them), and `report` writes `RESULTS/pretraining.*`.
"""

from __future__ import annotations

from pathlib import Path

from hgeo.cli_errors import fail, positive_int


def _fail(command: str, message) -> int:
    """`hgeo experiment COMMAND: message` as one line on stderr; the exit status 2."""
    return fail(f'hgeo experiment {command}', message)


def _default(args, name: str) -> Path:
    return Path('experiments') / args.protocol_obj.name / name


def _rows(text: str | None) -> list[str] | None:
    return [r.strip() for r in text.split(',') if r.strip()] if text else None


def add_experiment(sub) -> None:
    p = sub.add_parser('experiment', help='the paper\'s tables on held-out synthetic data, over seeds')
    cmds = p.add_subparsers(dest='experiment_command', required=True)  # parsers of hgeo's class: one-line errors

    def common(q, table: bool = True):
        q.add_argument('--protocol', required=True, help='protocol name (configs/experiments/NAME.toml) or file')
        if table:
            q.add_argument('--table', required=True, help='a table of the protocol ([experiment.tables.NAME])')

    q = cmds.add_parser('prepare', help='generate the train / held-out val / OOD val splits through simdata '
                                       'and cache their priors')
    common(q, table=False)
    q.add_argument('--out', help='data folder (default experiments/<protocol>/data)')
    q.add_argument('--workers', type=positive_int, help='simdata generate --workers (default: the protocol\'s)')
    q.add_argument('--pretraining-only', action='store_true',
                   help='only the targets of [experiment.pretraining] (DATA/shifts/), not the splits')
    q.set_defaults(func=prepare_cmd)

    q = cmds.add_parser('run', help='train and score every (row, seed) of a table; finished runs are reused')
    common(q)
    q.add_argument('--data', help='prepared data (default experiments/<protocol>/data)')
    q.add_argument('--runs', help='run folders (default experiments/<protocol>/runs)')
    q.add_argument('--seeds', type=positive_int, help='seeds per row (default: the protocol\'s [experiment] seeds)')
    q.add_argument('--rows', help='comma-separated rows (default: all)')
    q.add_argument('--workers', type=positive_int, default=1, help='runs in parallel (threads split among them)')
    pretraining_args(q)
    q.set_defaults(func=run_cmd)

    q = cmds.add_parser('report', help='write RESULTS/<table>.json, .md and .png from the finished runs')
    common(q)
    q.add_argument('--runs', help='run folders (default experiments/<protocol>/runs)')
    q.add_argument('--results', help='output folder (default experiments/<protocol>/results)')
    q.add_argument('--seeds', type=positive_int, help='seeds per row (default: the protocol\'s)')
    q.add_argument('--data', help='--table pretraining: prepared data (default experiments/<protocol>/data)')
    q.add_argument('--pretrained', help='--table pretraining: the checkpoints the runs were fine-tuned from')
    q.set_defaults(func=report_cmd)

    q = cmds.add_parser('check', help='fail when a row\'s mean moved outside the interval of a stored report')
    common(q)
    q.add_argument('--against', required=True, help='a stored <table>.json')
    q.add_argument('--runs', help='run folders (default experiments/<protocol>/runs)')
    q.add_argument('--rows', help='comma-separated rows (default: every row of the stored report)')
    q.add_argument('--seeds', type=positive_int, help='seeds per row (default: the protocol\'s)')
    q.set_defaults(func=check_cmd)

    q = cmds.add_parser('references', help='score the constant and nearest-prior reference predictors on a '
                                           'prepared split: DATA/references/<split>.json')
    common(q, table=False)
    q.add_argument('--data', help='prepared data (default experiments/<protocol>/data)')
    q.add_argument('--split', default='val', help='the protocol split scored: val (default) or ood')
    q.add_argument('--const-frames', type=positive_int, default=8,
                   help='training frames the constant predictor tries (default 8)')
    q.add_argument('--max-shift', type=float, default=3.0,
                   help='largest shift in x and y, metres, of the nearest-prior search (default 3)')
    q.add_argument('--benchmark', choices=('centerline', 'lanesegment', 'vectormap'), default='centerline',
                   help='lanesegment / vectormap: the lane-segment or vector-map constant guess, '
                        'DATA/references/<split>-<benchmark>.json')
    q.set_defaults(func=references_cmd)


def pretraining_args(q) -> None:
    q.add_argument('--shifts', help='--table pretraining: comma-separated targets (default: all)')
    q.add_argument('--frames', help='--table pretraining: comma-separated frame counts (default: all)')
    q.add_argument('--freeze', help='--table pretraining: comma-separated freeze variants (default: all)')
    q.add_argument('--pretrained', help="--table pretraining: fine-tune these checkpoints ('{seed}' in the path) "
                                        'instead of training the pretrain runs')


def _frames(text: str | None) -> list[int] | None:
    if not text:
        return None
    try:
        return [int(x) for x in _rows(text)]
    except ValueError:
        raise ValueError(f'--frames: expected comma-separated frame counts, got {text!r}') from None


def _load(args, command: str):
    from hgeo.experiment.pretraining import parse
    from hgeo.experiment.protocol import load_protocol
    args.protocol_obj = load_protocol(args.protocol)
    parse(args.protocol_obj)  # a bad [experiment.pretraining] fails before any work, as a bad row does
    return args.protocol_obj


def prepare_cmd(args) -> int:
    from hgeo.experiment.prepare import prepare
    from hgeo.experiment.protocol import ProtocolError

    try:
        protocol = _load(args, 'prepare')
        out = Path(args.out) if args.out else _default(args, 'data')
        if args.pretraining_only and protocol.pretraining is None:
            raise ProtocolError(f'--pretraining-only: {protocol.path} has no [experiment.pretraining] table')
        if not args.pretraining_only:
            prepare(protocol, out, args.workers, echo=print, progress=True)
        from hgeo.experiment.pretraining import prepare_shifts
        prepare_shifts(protocol, out, args.workers or protocol.workers, echo=print, progress=True)
    except (ProtocolError, ValueError) as e:
        return _fail('prepare', e)
    except Exception as e:  # noqa: BLE001 - a failed segment (simdata's GenerateError) and the like, in one line
        return _fail('prepare', f'{type(e).__name__}: {e}')
    print(f'hgeo experiment prepare: {protocol.name} -> {out}')
    return 0


def run_cmd(args) -> int:
    from hgeo.experiment.protocol import ProtocolError
    from hgeo.experiment.run import run_table
    from simdata.signals import Terminated, sigterm_interrupts

    try:
        protocol = _load(args, 'run')
        data = Path(args.data) if args.data else _default(args, 'data')
        runs = Path(args.runs) if args.runs else _default(args, 'runs')
        with sigterm_interrupts():  # SIGTERM stops the runs as Ctrl-C does (run_table stops its workers)
            if args.table == 'pretraining' and protocol.pretraining is not None:
                from hgeo.experiment.pretraining import run_pretraining
                results = run_pretraining(protocol, data, runs, seeds=args.seeds, shifts=_rows(args.shifts),
                                          frames=_frames(args.frames), freeze=_rows(args.freeze),
                                          pretrained=args.pretrained, workers=args.workers, echo=print)
            else:
                results = run_table(protocol, args.table, data, runs, seeds=args.seeds, rows=_rows(args.rows),
                                    workers=args.workers, echo=print)
    except (ProtocolError, ValueError, OSError) as e:
        return _fail('run', e)
    except KeyboardInterrupt as e:
        _fail('run', f'{"terminated (SIGTERM)" if isinstance(e, Terminated) else "interrupted"}: '
                     'run it again to resume')
        return 143 if isinstance(e, Terminated) else 130
    failed = [r for r in results if r.status == 'failed']
    counts = {s: sum(r.status == s for r in results) for s in ('done', 'reused', 'failed')}
    print(f'hgeo experiment run: {args.table}: {counts["done"]} done, {counts["reused"]} reused, '
          f'{counts["failed"]} failed -> {runs}')
    for r in failed:
        print(f'  failed: {r.row} seed {r.seed}: {r.error} (log: {r.path / "log.txt"})')
    return 1 if failed else 0


def report_cmd(args) -> int:
    from hgeo.experiment.protocol import ProtocolError
    from hgeo.experiment.report import build, write

    try:
        protocol = _load(args, 'report')
        runs = Path(args.runs) if args.runs else _default(args, 'runs')
        if args.table == 'pretraining' and protocol.pretraining is not None:
            return _pretraining_report(args, protocol, runs)
        report = build(protocol, args.table, runs, args.seeds)
        if not any(r['seeds'] for r in report['rows'].values()):
            return _fail('report', f'{runs}: no finished run of table {args.table}: run hgeo experiment run first')
        paths = write(report, Path(args.results) if args.results else _default(args, 'results'))
    except (ProtocolError, ValueError, OSError) as e:
        return _fail('report', e)
    from hgeo.experiment.report import markdown
    print(markdown(report))
    print('hgeo experiment report: ' + ', '.join(map(str, paths)))
    return 0


def _pretraining_report(args, protocol, runs) -> int:
    from hgeo.experiment import pretraining_report as pr

    data = Path(args.data) if args.data else _default(args, 'data')
    report = pr.build(protocol, runs, data, seeds=args.seeds, pretrained=args.pretrained)
    paths = pr.write(report, Path(args.results) if args.results else _default(args, 'results'))
    print(pr.markdown(report))
    print('hgeo experiment report: ' + ', '.join(map(str, paths)))
    return 0


def check_cmd(args) -> int:
    from hgeo.experiment.check import compare, load_stored
    from hgeo.experiment.protocol import ProtocolError
    from hgeo.experiment.report import build

    try:
        protocol = _load(args, 'check')
        stored = load_stored(args.against)
        runs = Path(args.runs) if args.runs else _default(args, 'runs')
        current = build(protocol, args.table, runs, args.seeds)
        moved, checked = compare(current, stored, _rows(args.rows))
    except (ProtocolError, ValueError, OSError) as e:
        return _fail('check', e)
    if stored.get('protocol_hash') != protocol.hash:
        print(f'note: {args.against} was made from another version of the protocol '
              f'({str(stored.get("protocol_hash"))[:12]}, now {protocol.hash[:12]})')
    for m in moved:
        print(f'moved: {m.line()}')
    verdict = 'FAILED' if moved else 'ok'
    print(f'hgeo experiment check: {verdict}: {len(moved)} of {checked} values outside the stored intervals '
          f'of {args.against}')
    return 1 if moved else 0



def references_cmd(args) -> int:
    import time

    from hgeo.experiment.protocol import ProtocolError
    from hgeo.experiment.references import references_path, summary_line, write_references

    if not 0 <= args.max_shift <= 20:
        return _fail('references', f'--max-shift: expected metres in [0, 20], got {args.max_shift}')
    t = time.perf_counter()
    try:
        protocol = _load(args, 'references')
        data = Path(args.data) if args.data else _default(args, 'data')
        if args.benchmark in ('lanesegment', 'vectormap'):
            from hgeo.experiment import segment_references as sr
            record = sr.write_segment_references(protocol, data, args.split, args.const_frames, args.benchmark)
            for name, ref in record['references'].items():
                print(sr.summary_line(name, ref))
            print(f'hgeo experiment references: {protocol.name} {args.split}: computed in '
                  f'{time.perf_counter() - t:.1f} s -> {sr.segment_references_path(data, args.split, args.benchmark)}')
            return 0
        record, reused = write_references(protocol, data, args.split, args.const_frames, args.max_shift,
                                          progress=True)
    except (ProtocolError, ValueError, OSError) as e:
        return _fail('references', e)
    for name, ref in record['references'].items():
        print(summary_line(name, ref))
    how = 'reused' if reused else f'computed in {time.perf_counter() - t:.1f} s'
    print(f'hgeo experiment references: {protocol.name} {args.split}: {how} -> {references_path(data, args.split)}')
    return 0

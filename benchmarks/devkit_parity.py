"""Parity of hgeo.metrics with the official OpenLane-V2 devkit (openlanev2==2.1.0).

    .venv/bin/python benchmarks/devkit_parity.py [--cases 300] [--seed 0]
        [--devkit-python .venv-devkit/bin/python] [--no-real] [--timing-frames 5]

Scores seeded random evaluation cases (centerline and lane-segment,
`hgeo.metrics.parity_cases`) with `hgeo.metrics` in-process and with the devkit
under its own Python 3.8 / numpy 1.23 (`hgeo.metrics.devkit_parity.score_cases`),
and prints, per metric, the max absolute difference over all cases and the
worst case, then ms/frame of both evaluators.

Tie order: a case whose metrics depend on how the default-kind argsorts order
equal confidences is compared with both evaluators' argsorts made stable
(`hgeo.metrics.devkit_parity`; docs/metrics.md); how many there are, and how
far the default orders differ, is printed.

Also scored (unless --no-real): generated data (`simdata generate crossroad`)
with oracle submissions (perfect, shifted, with dropped lanes and random
confidences), and a timing scene of benchmark size (50 GT x 300 predicted
lanes per frame, `benchmarks/metrics.py`'s scene).

Exit status: 0 when every compared metric is within --tolerance (1e-6), 1 otherwise.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)
sys.path.insert(0, ROOT)
sys.path.insert(0, HERE)

from hgeo.metrics import devkit_parity as parity
from hgeo.metrics.parity_cases import BENCHMARKS, SUBMISSION_META, Case, generated_cases, random_cases


def build_cases(args, tmp: str) -> list[Case]:
    benchmarks = BENCHMARKS if args.benchmark == 'both' else (args.benchmark,)
    cases = random_cases(benchmarks, args.seed, args.cases)
    if not args.no_real:
        cases += generated_cases(tmp, benchmarks=benchmarks)
    if args.timing_frames > 0 and 'centerline' in benchmarks:
        from metrics import scene  # benchmarks/metrics.py
        gt, sub = scene(args.timing_frames)
        sub = dict(sub, **{k: v for k, v in SUBMISSION_META.items() if k != 'method'})
        cases.append(Case('timing-50x300', 'timing scene', 'timing-50x300', 'centerline', gt, sub, timing=True))
    return cases


def report_group(group: str, members: list, tolerance: float) -> None:
    compared = [s for s in members if s.compared() is not None]
    print(f'\n{group}: {len(compared)} cases')
    for k, (diff, label) in parity.worst_differences(members).items():
        print(f'  {k:9s} max |ours - devkit| = {diff:.3e}   worst case: {label}')
    dep = [s for s in members if s.dependent and s.devkit and 'metrics' in s.devkit]
    print(f'  cases with tied lane/area/element confidences: {sum(s.ties for s in members)}; '
          f'tie-order dependent: {len(dep)} (compared with both evaluators\' argsorts made stable)')
    if dep:
        gaps = [max((abs(s.ours[k] - s.devkit['metrics'][k]) for k in s.devkit['metrics'] if k in s.ours),
                    default=0.0) for s in dep]
        differ = sum(g > tolerance for g in gaps)
        print(f'  with default argsorts (devkit numpy 1.23 vs ours numpy {np.__version__}), '
              f'{differ} of the {len(dep)} differ by > {tolerance:g} (max {max(gaps):.3e})')


def report_timing(groups: dict) -> None:
    print('\nms/frame (ours in-process, one thread; devkit evaluate() alone, F-score stubbed out):')
    for group, members in groups.items():
        for benchmark in BENCHMARKS:
            rows = [s for s in members if s.case.benchmark == benchmark and s.devkit and 'metrics' in s.devkit]
            if not rows:
                continue
            frames = sum(s.frames for s in rows)
            o = 1e3 * sum(s.seconds for s in rows) / frames
            d = 1e3 * sum(s.devkit['seconds'] for s in rows) / frames
            print(f'  {group:26s} {benchmark:12s} {frames:5d} frames: ours {o:8.2f}, devkit {d:8.1f} '
                  f'-> speed-up {d / o:5.1f}x')


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--cases', type=int, default=300, help='random cases per benchmark')
    parser.add_argument('--seed', type=int, default=0, help='first case seed')
    parser.add_argument('--devkit-python', default=os.path.join(ROOT, '.venv-devkit', 'bin', 'python'))
    parser.add_argument('--benchmark', choices=['centerline', 'lanesegment', 'both'], default='both')
    parser.add_argument('--no-real', action='store_true', help='skip the generated-data cases')
    parser.add_argument('--timing-frames', type=int, default=5, help='frames of the 50 x 300 timing scene (0: skip)')
    parser.add_argument('--jobs', type=int, default=min(4, os.cpu_count() or 1), help='devkit subprocesses')
    parser.add_argument('--tolerance', type=float, default=1e-6)
    parser.add_argument('--json', help='write the per-case results here')
    args = parser.parse_args(argv)
    if not os.path.exists(args.devkit_python):
        print(f'devkit interpreter not found: {args.devkit_python} (build it with `make devkit`)', file=sys.stderr)
        return 2
    with tempfile.TemporaryDirectory(prefix='hgeo-parity-') as tmp:
        cases = build_cases(args, tmp)
        print(f'scoring {len(cases)} cases with the devkit ({args.devkit_python}, {args.jobs} processes) ...',
              flush=True)
        start = time.perf_counter()
        scored = parity.score_cases(cases, args.devkit_python, tmp, args.jobs)
        print(f'scored in {time.perf_counter() - start:.0f} s')
    for s in scored:
        for err in s.errors:
            print(f'  devkit error on {s.case.id}: {err}')
    groups: dict = {}
    for s in scored:
        groups.setdefault(s.case.group, []).append(s)
    for group, members in groups.items():
        report_group(group, members, args.tolerance)
    report_timing(groups)
    if args.json:
        with open(args.json, 'w') as f:
            json.dump({s.case.id: {'group': s.case.group, 'label': s.case.label, 'benchmark': s.case.benchmark,
                                   'ours': s.ours, 'ours_stable': s.ours_stable, 'seconds': s.seconds,
                                   'frames': s.frames, 'dependent': s.dependent, 'ties': s.ties,
                                   'devkit': s.devkit, 'devkit_stable': s.devkit_stable} for s in scored},
                      f, indent=1, default=float)
    worst = max((d for d, _ in parity.worst_differences(scored).values()), default=0.0)
    ok = parity.parity_ok(scored, args.tolerance)
    print(f'\nparity {"OK" if ok else "FAILED"}: max difference {worst:.3e} (tolerance {args.tolerance:g})')
    return 0 if ok else 1


if __name__ == '__main__':
    sys.exit(main())

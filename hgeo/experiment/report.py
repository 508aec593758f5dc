"""`hgeo experiment report`: a table's runs gathered into numbers, a Markdown table and a figure.

    RESULTS/<table>.json   every number: per row and seed the run's metrics, per row and metric the
                           mean and 95 % t-interval over seeds, the paired difference to the baseline
                           with its interval and the verdict; the protocol's name and hash, the git revision
    RESULTS/<table>.md     the table (held-out val, then out-of-distribution val, then missing views)
    RESULTS/<table>.png    bars with 95 % CI whiskers per row and metric; with missing views, the drop
                           of DET_l and OLS with each camera dropped, per row

Columns: DET_l, TOP_ll, DET_t, TOP_lt, OLS (OpenLane-V2 centerline metrics on the held-out split; for a
table of lane-segment rows, `model.task = "lanesegment"`, AP_ls, AP_ped, mAP and TOP_lsls, `hgeo.experiment.tasks`),
#params, train s/step (median logged step time), eval ms/frame (`hgeo eval` wall time per frame, data
loading and scoring included). Held-out val also shows two continuous diagnostics beside them
(`hgeo.diagnostics.summary_columns`, not OpenLane-V2 metrics): the median over GT lanes of the
Fréchet distance to the nearest prediction, and the fraction of GT lanes with a prediction within
3 m; runs scored before they existed show "–" (NaN in the JSON).
"""

from __future__ import annotations

import json
import math
from pathlib import Path

from hgeo.diagnostics import SUMMARY_COLUMNS
from hgeo.experiment.protocol import Protocol
from hgeo.experiment.run import EVAL_SPLITS, recorded_cameras, run_dir, run_spec
from hgeo.experiment.stats import paired_difference, t_interval, verdict
from hgeo.experiment.tasks import METRICS as TASK_METRICS
from hgeo.experiment.tasks import VERDICT_METRICS as TASK_VERDICT_METRICS
from hgeo.experiment.tasks import task_of
from simdata.files import atomic_write, atomic_write_figure, atomic_write_json

METRICS = TASK_METRICS['centerline']
COSTS = ('params', 'train_s_per_step', 'eval_ms_per_frame')
COST_TITLES = {'params': '#params', 'train_s_per_step': 'train s/step', 'eval_ms_per_frame': 'eval ms/frame'}
VERDICT_METRICS = TASK_VERDICT_METRICS['centerline']
#: the continuous diagnostics of held-out val, each with whether higher is better
DIAGNOSTICS = dict(zip(SUMMARY_COLUMNS, (False, True, True), strict=True))
DIAGNOSTIC_TITLES = {'median_matched_frechet_m': 'median Fréchet m', 'recall_3m': 'recall@3m',
                     'det_l_beyond_recall0': 'DET_l beyond recall 0'}
MISSING_VIEW_METRICS = ('DET_l', 'OLS')  # shown in the Markdown tables and the figure (the JSON has TOP_ll too)


def load_runs(protocol: Protocol, table_name: str, runs, seeds: int | None = None) -> tuple[dict, list]:
    """`{row: {seed: metrics}}` of the finished runs, and the (row, seed) pairs without one."""
    from hgeo.experiment.run import is_finished

    table = protocol.table(table_name)
    found: dict = {}
    missing = []
    for row in table.rows:
        found[row] = {}
        for seed in range(seeds or protocol.seeds):
            path = run_dir(runs, table_name, row, seed)
            if is_finished(path, run_spec(protocol, table, row, seed, recorded_cameras(path))):
                found[row][seed] = json.loads((path / 'metrics.json').read_text())
            else:
                missing.append([row, seed])
    return found, missing


def _values(runs: dict, get) -> dict:
    """`{seed: value}` of the runs where `get(metrics)` is a finite number."""
    out = {}
    for seed, m in runs.items():
        try:
            v = float(get(m))
        except (KeyError, TypeError):
            continue
        if math.isfinite(v):
            out[seed] = v
    return out


def _summary(values: dict, base: dict | None, higher_is_better: bool | None) -> dict:
    s = t_interval(list(values.values())).to_dict()
    s['values'] = {str(k): v for k, v in sorted(values.items())}
    if base is not None:
        d = paired_difference(values, base)
        s['diff'] = d.to_dict()
        if higher_is_better is not None:
            s['verdict'] = verdict(d, higher_is_better)
    return s


def build(protocol: Protocol, table_name: str, runs, seeds: int | None = None) -> dict:
    """The report of a table (what `<table>.json` holds), from the finished runs under `runs`."""
    from hgeo.train.checkpoint import git_revision

    table = protocol.table(table_name)
    found, missing = load_runs(protocol, table_name, runs, seeds)
    base_runs = found[table.baseline]
    cameras = _cameras(found)
    task = task_of(table.rows[table.baseline].config)
    metrics, diagnostics = TASK_METRICS[task], DIAGNOSTICS if task == 'centerline' else {}
    rows = {}
    for name, row in table.rows.items():
        r = found[name]
        entry = {'overrides': row.overrides, 'untrained': row.untrained, 'seeds': sorted(r),
                 'runs': {str(s): m for s, m in sorted(r.items())}}
        for split in EVAL_SPLITS:
            entry[split] = {}
            columns = {m: True for m in metrics} | (diagnostics if split == 'val' else {})
            for metric, higher_is_better in columns.items():
                def get(m, split=split, metric=metric):
                    return m['scores'][split]['all'][metric]
                entry[split][metric] = _summary(_values(r, get), _values(base_runs, get), higher_is_better)
        for cost in COSTS:
            entry[cost] = _summary(_values(r, lambda m, c=cost: m[c]), _values(base_runs, lambda m, c=cost: m[c]), None)
        if table.missing_views:
            entry['missing_views'] = _missing_views(r, base_runs, cameras)
        rows[name] = entry
    return {'table': table_name, 'protocol': protocol.name, 'protocol_file': protocol.path.name,
            'protocol_hash': protocol.hash, 'git_revision': git_revision(), 'baseline': table.baseline,
            'confidence': 0.95, 'missing_views': table.missing_views, 'cameras': list(cameras), 'task': task,
            'metrics': list(metrics), 'verdict_metrics': list(TASK_VERDICT_METRICS[task]), 'rows': rows,
            'missing_runs': missing}


def _drop(m: dict, cam: str, metric: str) -> float:
    val = m['scores']['val']
    return val[cam][metric] - val['all'][metric]


def _cameras(found: dict) -> tuple[str, ...]:
    """The cameras the runs dropped one at a time (the dataset's, in its order), from their val scores."""
    for r in found.values():
        for m in r.values():
            return tuple(c for c in m['scores']['val'] if c != 'all')
    return ()


def _missing_views(r: dict, base: dict, cameras: tuple[str, ...]) -> dict:
    """Per camera and metric: the drop (dropped - all views; negative = worse) over seeds, its
    difference to the baseline's drop (> 0: degrades less) and the verdict; and the mean over cameras."""
    out: dict = {}
    for metric in ('DET_l', 'TOP_ll', 'OLS'):
        per = {}
        for cam in [*cameras, 'mean']:
            if cam == 'mean':
                def get(m, metric=metric):
                    return sum(_drop(m, c, metric) for c in cameras) / len(cameras)
            else:
                def get(m, cam=cam, metric=metric):
                    return _drop(m, cam, metric)
            s = _summary(_values(r, get), _values(base, get), True)
            full = t_interval(list(_values(r, lambda m, metric=metric: m['scores']['val']['all'][metric]).values()))
            s['relative'] = s['mean'] / full.mean if full.n and full.mean > 0 else math.nan
            per[cam] = s
        out[metric] = per
    return out


def _fmt(x: float, digits: int = 3) -> str:
    return 'n/a' if x is None or not math.isfinite(x) else f'{x:.{digits}f}'


def _cell(s: dict, digits: int = 3) -> str:
    if not s['n']:
        return 'n/a'
    if s['n'] < 2:
        return _fmt(s['mean'], digits)
    return f'{_fmt(s["mean"], digits)} [{_fmt(s["low"], digits)}, {_fmt(s["high"], digits)}]'


def _cost_cell(s: dict, cost: str) -> str:
    if not s['n']:
        return 'n/a'
    if cost == 'params':
        return f'{s["mean"]:,.0f}'
    return _fmt(s['mean'], 3 if cost == 'train_s_per_step' else 1)


def _diff_cells(s: dict, baseline: bool) -> list[str]:
    if baseline:
        return ['(baseline)', '']
    d = s['diff']
    return [_cell(d), s['verdict']]


def markdown(report: dict) -> str:
    """The report as Markdown: val table with costs and verdicts, ood table, missing-view table."""
    base = report['baseline']
    rows = report['rows']
    metrics = report.get('metrics', METRICS)
    verdicts = report.get('verdict_metrics', VERDICT_METRICS)
    diagnostics = DIAGNOSTICS if report.get('task', 'centerline') == 'centerline' else {}
    lines = [f'# {report["table"]}', '',
             (f'Protocol `{report["protocol"]}` (`{report["protocol_file"]}`, sha256 {report["protocol_hash"][:12]}), '
             f'git {report["git_revision"]}. Mean [95 % t-interval] over seeds; '
             f'Δ = paired difference to `{base}` with its interval; a verdict is "better" or "worse" only when '
             'that interval excludes 0.'), '']
    if report['missing_runs']:
        lines += ['Missing runs (not finished or failed): '
                  + ', '.join(f'{r} seed {s}' for r, s in report['missing_runs']), '']
    for split, title in (('val', 'Held-out val'), ('ood', 'Out-of-distribution val')):
        head = ['row', 'seeds', *metrics]
        if split == 'val':
            head += [DIAGNOSTIC_TITLES[c] for c in diagnostics] + [COST_TITLES[c] for c in COSTS]
        for m in verdicts:
            head += [f'Δ {m}', f'verdict {m}']
        lines += [f'## {title}', '', '| ' + ' | '.join(head) + ' |', '|' + '---|' * len(head)]
        for name, r in rows.items():
            cells = [f'`{name}`', str(len(r['seeds']))] + [_cell(r[split][m]) for m in metrics]
            if split == 'val':
                cells += [_cell(r[split][c]) if r[split].get(c, {}).get('n') else '–' for c in diagnostics]
                cells += [_cost_cell(r[c], c) for c in COSTS]
            for m in verdicts:
                cells += _diff_cells(r[split][m], name == base)
            lines.append('| ' + ' | '.join(cells) + ' |')
        lines.append('')
    if report['missing_views']:
        lines += ['## Missing views (held-out val)', '',
                  ('A metric with one camera dropped minus the same metric with all views (negative: worse), per '
                  'camera and the mean over the cameras; rel. = mean drop / all-view value; Δ and verdict compare the '
                  f'mean drop with `{base}`\'s ("better": degrades less).'), '']
        cameras = report['cameras']
        head = ['row', *cameras, 'mean', 'rel.', 'Δ mean drop', 'verdict']
        for metric in MISSING_VIEW_METRICS:
            lines += [f'### {metric}', '', '| ' + ' | '.join(head) + ' |', '|' + '---|' * len(head)]
            for name, r in rows.items():
                mv = r['missing_views'][metric]
                cells = [f'`{name}`'] + [_cell(mv[c]) for c in cameras] + [_cell(mv['mean']),
                                                                            _fmt(mv['mean']['relative'], 2)]
                cells += _diff_cells(mv['mean'], name == base)
                lines.append('| ' + ' | '.join(cells) + ' |')
            lines.append('')
    return '\n'.join(lines)


def figure(report: dict, path) -> None:
    """Bars with 95 % CI whiskers per row and metric (val); with missing views, the per-camera drops."""

    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    rows = list(report['rows'])
    metrics = report.get('metrics', METRICS)
    n_panels = len(metrics)
    mv = report['missing_views']
    fig, axes = plt.subplots(2 if mv else 1, n_panels if not mv else max(n_panels, 2),
                             figsize=(3.2 * n_panels, 3.4 * (2 if mv else 1)), squeeze=False)
    colors = plt.rcParams['axes.prop_cycle'].by_key()['color']
    for ax, metric in zip(axes[0], metrics, strict=False):
        means, err_lo, err_hi = [], [], []
        for name in rows:
            s = report['rows'][name]['val'][metric]
            m = s['mean'] if s['n'] else 0.0
            means.append(m)
            ok = s['n'] >= 2 and math.isfinite(s['low'])
            err_lo.append(m - s['low'] if ok else 0.0)
            err_hi.append(s['high'] - m if ok else 0.0)
        x = range(len(rows))
        ax.bar(x, means, yerr=[err_lo, err_hi], capsize=3, color=[colors[i % len(colors)] for i in x])
        ax.set_xticks(list(x), rows, rotation=45, ha='right', fontsize=7)
        ax.set_title(f'{metric} (val)', fontsize=9)
        ax.set_ylim(bottom=0)
    if mv:
        cameras = report['cameras']
        for ax, metric in zip(axes[1], MISSING_VIEW_METRICS, strict=False):
            for i, name in enumerate(rows):
                per = report['rows'][name]['missing_views'][metric]
                ys = [per[c]['mean'] for c in cameras]
                lo = [per[c]['mean'] - per[c]['low'] if per[c]['n'] >= 2 else 0.0 for c in cameras]
                hi = [per[c]['high'] - per[c]['mean'] if per[c]['n'] >= 2 else 0.0 for c in cameras]
                ax.errorbar(range(len(cameras)), ys, yerr=[lo, hi], marker='o', capsize=2, label=name,
                            color=colors[i % len(colors)])
            ax.axhline(0, color='0.5', lw=0.8)
            ax.set_xticks(range(len(cameras)), [c.replace('CAM_', '') for c in cameras], rotation=45,
                          ha='right', fontsize=7)
            ax.set_title(f'{metric} drop, one camera dropped', fontsize=9)
            ax.legend(fontsize=6)
        for ax in axes[1][2:]:
            ax.axis('off')
    fig.suptitle(f'{report["table"]} ({report["protocol"]}, 95 % CI over seeds)', fontsize=10)
    fig.tight_layout()
    atomic_write_figure(path, fig, dpi=110, metadata={'Software': None})


def write(report: dict, results) -> list[Path]:
    """Write `<table>.json`, `<table>.md` and `<table>.png` under `results`; their paths."""
    results = Path(results)
    name = report['table']
    paths = [results / f'{name}.json', results / f'{name}.md', results / f'{name}.png']
    atomic_write_json(paths[0], report, indent=2, allow_nan=True)
    atomic_write(paths[1], markdown(report).encode())
    figure(report, paths[2])
    return paths

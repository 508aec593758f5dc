"""`hgeo experiment report --table pretraining`: the pretraining table's runs gathered into numbers.

    RESULTS/pretraining.json   per target, frame count and arm (scratch, finetune_<freeze>; zero_shot
                               per target): each seed's final held-out DET_l, TOP_ll and OLS, their mean
                               and 95 % t-interval; for fine-tuning the paired difference to scratch with
                               its verdict, and the steps it needs to reach the scratch run's final DET_l
                               (same seed; its curve starts at the zero-shot score); the mean learning
                               curves with their intervals
    RESULTS/pretraining.md     one table per target
    RESULTS/pretraining.png    DET_l learning curves, fine-tuning against scratch, one panel per
                               (target, frame count), mean over seeds with the 95 % band (clipped to
                               [0, 1]), the references as horizontal lines
"""

from __future__ import annotations

import json
import math
from pathlib import Path

from hgeo.experiment.pretraining import METRICS, VERDICT_METRICS, parse, plan, references_file, shift_data
from hgeo.experiment.protocol import Protocol
from hgeo.experiment.run import is_finished
from hgeo.experiment.stats import paired_difference, t_interval, verdict
from simdata.files import atomic_write, atomic_write_figure, atomic_write_json


def _final(metrics: dict) -> dict:
    return {k: metrics['scores']['val']['all'][k] for k in METRICS}


def _curve(metrics: dict, start: dict | None) -> list[dict]:
    points = list(metrics.get('curve', ()))
    if start is not None and (not points or points[0]['step'] > 0):
        points = [{'step': 0, **start}] + points
    return points


def steps_to_reach(points: list[dict], target: float, metric: str = 'DET_l') -> int | None:
    """The first step of a learning curve whose `metric` is at least `target`, or None.

    Args:
        points: `[{'step', metric: value}]` in step order.
    """
    for p in points:
        if p.get(metric, -math.inf) >= target:
            return int(p['step'])
    return None


def _mean_curve(curves: dict) -> dict:
    """`{'steps', metric: {'mean', 'low', 'high'}}` over the seeds' curves at the steps they all have."""
    if not curves:
        return {}
    steps = sorted(set.intersection(*({p['step'] for p in c} for c in curves.values())))
    out: dict = {'steps': steps}
    for m in METRICS:
        ivs = [t_interval([next(p[m] for p in c if p['step'] == s) for c in curves.values()]) for s in steps]
        out[m] = {'mean': [iv.mean for iv in ivs], 'low': [iv.low for iv in ivs], 'high': [iv.high for iv in ivs]}
    return out


def build(protocol: Protocol, runs, data='.', *, seeds: int | None = None, pretrained: str | None = None) -> dict:
    """The report of the finished runs of the pretraining table (see the module docstring)."""
    table = parse(protocol)
    planned = [p for p in plan(protocol, data, runs, seeds=seeds, pretrained=pretrained) if p.shift]
    found: dict = {}
    missing = []
    for p in planned:
        if is_finished(p.path, p.spec):
            found.setdefault(p.shift, {}).setdefault((p.arm, p.frames), {})[p.seed] = \
                json.loads((p.path / 'metrics.json').read_text())
        else:
            missing.append([p.shift, p.spec['row'], p.seed])
    report = {'protocol': protocol.name, 'protocol_hash': protocol.hash, 'table': 'pretraining',
              'pretrained': pretrained or 'the table\'s pretrain runs', 'steps': table.spec.steps,
              'every': table.spec.every, 'frames': list(table.spec.frames), 'shifts': {}, 'missing': missing}
    for shift in table.shifts:
        runs_of = found.get(shift, {})
        zero = {s: _final(m) for s, m in runs_of.get(('zero_shot', 0), {}).items()}
        entry = {'zero_shot': {'seeds': zero, 'stats': _stats(zero)}, 'frames': {},
                 'references': _references(shift_data(data, shift))}
        for n in table.spec.frames:
            scratch = runs_of.get(('scratch', n), {})
            scratch_final = {s: _final(m) for s, m in scratch.items()}
            arms = {'scratch': _arm(scratch, None, {})}
            for variant in table.finetune:
                ft = runs_of.get((f'finetune_{variant}', n), {})
                arm = _arm(ft, zero, scratch_final)
                finals = {s: _final(m) for s, m in ft.items()}
                arm['diff'] = {}
                arm['verdict'] = {}
                for m in VERDICT_METRICS:
                    d = paired_difference({s: v[m] for s, v in finals.items()},
                                          {s: v[m] for s, v in scratch_final.items()})
                    arm['diff'][m] = d.to_dict()
                    arm['verdict'][m] = verdict(d)
                gain = paired_difference({s: v['DET_l'] for s, v in finals.items()},
                                         {s: v['DET_l'] for s, v in zero.items()})
                arm['gain_over_zero_shot'] = {'DET_l': gain.to_dict(), 'verdict': verdict(gain)}
                arms[f'finetune_{variant}'] = arm
            entry['frames'][str(n)] = arms
        report['shifts'][shift] = entry
    return report


def _references(root: Path) -> dict:
    """`{name: {metric: value}}` of the references `prepare` stored for a target ({} without them)."""
    try:
        refs = json.loads(references_file(root).read_text())['references']
    except (OSError, ValueError, KeyError):
        return {}
    return {name: {m: ref['metrics'][m] for m in METRICS} for name, ref in refs.items()}


def _stats(finals: dict) -> dict:
    return {m: t_interval([v[m] for v in finals.values()]).to_dict() for m in METRICS}


def _arm(runs_of_arm: dict, zero: dict | None, scratch_final: dict) -> dict:
    finals = {s: _final(m) for s, m in runs_of_arm.items()}
    curves = {s: _curve(m, zero.get(s) if zero is not None else None) for s, m in runs_of_arm.items()}
    arm = {'seeds': finals, 'stats': _stats(finals), 'curve': _mean_curve(curves),
           'train_s_per_step': _median([m.get('train_s_per_step', math.nan) for m in runs_of_arm.values()]),
           'train_seconds': _median([m.get('train_seconds', math.nan) for m in runs_of_arm.values()])}
    if scratch_final:
        reach = {s: steps_to_reach(curves[s], scratch_final[s]['DET_l']) for s in curves if s in scratch_final}
        got = sorted(v for v in reach.values() if v is not None)
        arm['steps_to_scratch'] = {'per_seed': reach, 'reached': len(got), 'of': len(reach),
                                   'median': _median(got) if got else None}
    return arm


def _median(values) -> float:
    xs = sorted(v for v in values if v is not None and math.isfinite(v))
    if not xs:
        return math.nan
    mid = len(xs) // 2
    return float(xs[mid]) if len(xs) % 2 else (xs[mid - 1] + xs[mid]) / 2


def _ci(iv: dict, signed: bool = False) -> str:
    if iv['n'] == 0:
        return '–'
    f = (lambda x: f'{x:+.3f}') if signed else (lambda x: f'{x:.3f}')
    if math.isnan(iv['low']):
        return f(iv['mean'])
    return f'{f(iv["mean"])} [{f(iv["low"])}, {f(iv["high"])}]'


def _seconds(value: float) -> str:
    return '–' if math.isnan(value) else f'{value:.2f}'


def _arm_title(name: str) -> str:
    """`finetune_none` -> `fine-tune`, `finetune_bev` -> `fine-tune, bev frozen`."""
    variant = name.removeprefix('finetune_')
    return 'fine-tune' if variant == 'none' else f'fine-tune, {variant} frozen'


def markdown(report: dict) -> str:
    """One Markdown table per target: the zero-shot row, then per frame count scratch and each fine-tuning."""
    lines = [(f'Pretraining ({report["protocol"]}): fine-tuning the pretrained model ({report["pretrained"]}) '
             f'against training from scratch, {report["steps"]} steps on the first N frames of each target; '
             'held-out val of the target, mean [95 % t] over seeds; Δ and its verdict are paired with scratch.'), '']
    for shift, entry in report['shifts'].items():
        lines += [f'**{shift}**', '',
                  ('| frames | run | DET_l | TOP_ll | OLS | Δ DET_l | verdict | Δ OLS | steps to scratch\'s DET_l | '
                  'Δ DET_l vs zero-shot | s/step |'),
                  '|---|---|---|---|---|---|---|---|---|---|---|']
        for name, ref in entry.get('references', {}).items():
            lines.append(f'| all | {name.replace("_", "-")} guess | {ref["DET_l"]:.3f} | {ref["TOP_ll"]:.3f} | '
                         f'{ref["OLS"]:.3f} | | | | | | |')
        z = entry['zero_shot']['stats']
        lines.append(f'| – | zero-shot | {_ci(z["DET_l"])} | {_ci(z["TOP_ll"])} | {_ci(z["OLS"])} | | | | | | |')
        for n, arms in entry['frames'].items():
            for name, arm in arms.items():
                s = arm['stats']
                if name == 'scratch':
                    lines.append(f'| {n} | scratch | {_ci(s["DET_l"])} | {_ci(s["TOP_ll"])} | {_ci(s["OLS"])} | | | | | | '
                                 f'{_seconds(arm["train_s_per_step"])} |')
                    continue
                if not arm['stats']['DET_l']['n']:
                    continue  # a variant not run (yet)
                reach = arm.get('steps_to_scratch') or {}
                steps = ('–' if not reach.get('of') else
                         f'{reach["median"]:.0f} ({reach["reached"]}/{reach["of"]})' if reach.get('reached') else
                         f'not reached (0/{reach["of"]})')
                lines.append(f'| {n} | {_arm_title(name)} | {_ci(s["DET_l"])} | {_ci(s["TOP_ll"])} | '
                             f'{_ci(s["OLS"])} | {_ci(arm["diff"]["DET_l"], True)} | {arm["verdict"]["DET_l"]} | '
                             f'{_ci(arm["diff"]["OLS"], True)} | {steps} | '
                             f'{_ci(arm["gain_over_zero_shot"]["DET_l"], True)} | {_seconds(arm["train_s_per_step"])} |')
        lines.append('')
    if report['missing']:
        lines.append(f'Not finished: {len(report["missing"])} runs '
                     f'({", ".join(f"{a}/{b} seed {c}" for a, b, c in report["missing"][:6])}'
                     f'{", ..." if len(report["missing"]) > 6 else ""}).')
    return '\n'.join(lines) + '\n'


def figure(report: dict):
    """DET_l learning curves: one panel per (target, frame count), scratch dashed, fine-tuning solid."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    shifts = list(report['shifts'])
    frames = [str(n) for n in report['frames']]
    fig, axes = plt.subplots(len(shifts), len(frames), figsize=(3.6 * len(frames), 2.8 * len(shifts)),
                             squeeze=False, sharey='row')
    colours = plt.rcParams['axes.prop_cycle'].by_key()['color']
    for i, shift in enumerate(shifts):
        for j, n in enumerate(frames):
            ax = axes[i][j]
            arms = report['shifts'][shift]['frames'].get(n, {})
            for k, (name, arm) in enumerate(arms.items()):
                c = arm.get('curve') or {}
                if not c.get('steps'):
                    continue
                scratch = name == 'scratch'
                colour = 'grey' if scratch else colours[k % len(colours)]
                mean, low, high = (c['DET_l'][key] for key in ('mean', 'low', 'high'))
                ax.plot(c['steps'], mean, ls='--' if scratch else '-', color=colour,
                        label='scratch' if scratch else _arm_title(name))
                if not any(math.isnan(x) for x in low):  # the band clipped to DET_l's range
                    ax.fill_between(c['steps'], [max(0.0, x) for x in low], [min(1.0, x) for x in high],
                                    color=colour, alpha=0.15, lw=0)
            for (name, ref), ls in zip(report['shifts'][shift].get('references', {}).items(), (':', '-.'), strict=False):
                ax.axhline(ref['DET_l'], color='k', ls=ls, lw=0.8, label=f'{name.replace("_", "-")} guess')
            ax.set_title(f'{shift}, {n} frames', fontsize=9)
            ax.set_ylim(bottom=0.0)
            ax.grid(alpha=0.3)
            if j == 0:
                ax.set_ylabel('held-out DET_l')
            if i == len(shifts) - 1:
                ax.set_xlabel('step')
            if i == 0 and j == 0:
                ax.legend(fontsize=7)
    fig.tight_layout()
    return fig


def write(report: dict, results) -> list[Path]:
    """RESULTS/pretraining.json, .md and .png, each written atomically."""
    results = Path(results)
    results.mkdir(parents=True, exist_ok=True)
    paths = [results / 'pretraining.json', results / 'pretraining.md', results / 'pretraining.png']
    atomic_write_json(paths[0], report, indent=2, allow_nan=True)
    atomic_write(paths[1], markdown(report).encode())
    atomic_write_figure(paths[2], figure(report), dpi=110)
    return paths

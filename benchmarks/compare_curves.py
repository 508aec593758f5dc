"""Several learning curves (benchmarks/learning_curve.py outputs) in one figure and one table.

    .venv/bin/python benchmarks/compare_curves.py --out docs/figures/cmp.png \
        RUN_A/learning_curve.json:"label A" RUN_B/learning_curve.json:"label B" ...

Draws train and held-out val DET_l against steps, one colour per label (train dashed, val solid), the
best constant predictor and the nearest-prior predictor of the first run that has them as grey lines, and prints a
Markdown table: DET_l (train / val), val TOP_ll and val OLS at every step the runs share, and each
run's median s/step. Runs given the same label (the seeds of one arm) are drawn as their mean, with
the band between their lowest and highest value.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path


def _load(spec: str) -> tuple[str, dict]:
    path, _, label = spec.partition(':')
    data = json.loads(Path(path).read_text())
    return label or data.get('title') or path, data


def table(runs: list[tuple[str, dict]]) -> str:
    """Markdown rows: one per run and step, DET_l train / val, val TOP_ll, val OLS, s/step."""
    lines = ['| run | step | train DET_l | val DET_l | val TOP_ll | val OLS | median s/step |',
             '|---|---:|---:|---:|---:|---:|---:|']
    for label, d in runs:
        for p in d['points']:
            if p['step'] == 0:
                continue
            lines.append(f"| {label} | {p['step']} | {p['train']['DET_l']:.4f} | {p['val']['DET_l']:.4f} | "
                         f"{p['val']['TOP_ll']:.4f} | {p['val']['OLS']:.3f} | {d.get('median_step_seconds', float('nan')):.2f} |")
    return '\n'.join(lines)


def arms(runs: list[tuple[str, dict]]) -> dict:
    """`{label: [run, ...]}` in the order the labels first appear."""
    out: dict = {}
    for label, d in runs:
        out.setdefault(label, []).append(d)
    return out


def curve(group: list[dict], part: str) -> tuple[list, list, list, list]:
    """(steps, lowest, mean, highest) of `part`'s DET_l over the runs of one arm, at the steps all of them have."""
    per_run = [{p['step']: p[part]['DET_l'] for p in d['points']} for d in group]
    steps = sorted(set.intersection(*(set(r) for r in per_run)))
    values = [[r[s] for r in per_run] for s in steps]
    return steps, [min(v) for v in values], [sum(v) / len(v) for v in values], [max(v) for v in values]


def figure(runs: list[tuple[str, dict]], out: Path) -> None:
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    from simdata.files import atomic_write_figure

    fig, ax = plt.subplots(figsize=(7, 4), dpi=120)
    for i, (label, group) in enumerate(arms(runs).items()):
        c = f'C{i}'
        n = f' ({len(group)} runs)' if len(group) > 1 else ''
        for part, style, alpha in (('val', '-o', 1.0), ('train', '--', 0.7)):
            steps, lo, mean, hi = curve(group, part)
            ax.plot(steps, mean, style, color=c, ms=3, alpha=alpha, label=f'{label}{n}: {part}')
            if len(group) > 1:
                ax.fill_between(steps, lo, hi, color=c, alpha=0.12 * alpha, lw=0)
    refs = next((d for _, d in runs if d.get('constant') or d.get('nearest_prior')), {})
    const = (refs.get('constant') or {}).get('best', {}).get('DET_l')
    if const is not None:
        ax.axhline(const, color='0.5', lw=1, label=f'constant predictor (val) {const:.3f}')
    near = (refs.get('nearest_prior') or {}).get('metrics', {}).get('DET_l')
    if near is not None:
        ax.axhline(near, color='0.5', ls=':', lw=1, label=f'nearest prior (val) {near:.3f}')
    ax.set_xlabel('step')
    ax.set_ylabel('DET_l')
    ax.grid(alpha=0.3)
    ax.legend(fontsize=6, ncol=2)
    fig.tight_layout()
    atomic_write_figure(out, fig)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    p.add_argument('runs', nargs='+', help='learning_curve.json[:label]')
    p.add_argument('--out', type=Path, required=True, help='PNG to write')
    args = p.parse_args()
    runs = [_load(s) for s in args.runs]
    figure(runs, args.out)
    print(table(runs))
    print(f'wrote {args.out}')


if __name__ == '__main__':
    main()

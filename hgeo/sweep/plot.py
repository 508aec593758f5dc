"""The sweep's figure: DET_l, TOP_ll, DET_t and OLS against the factor, one line per predictor.

Each point is the mean over the set's segments with its 95 % t-interval (a band); a value scored on
one segment has no band. DET_t, TOP_lt and OLS are not measured on segments without traffic
elements (`hgeo.sweep.run.TE_METRICS`); a panel none of whose segments has one says so.
"""

from __future__ import annotations

import math

from simdata.files import atomic_write_figure

PLOTTED = ('DET_l', 'TOP_ll', 'DET_t', 'OLS')


def figure(report: dict, path) -> None:
    """Write the PNG of a sweep report (`hgeo.sweep.run.report`) to `path`."""

    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(PLOTTED), figsize=(3.3 * len(PLOTTED), 3.2), squeeze=False)
    colors = plt.rcParams['axes.prop_cycle'].by_key()['color']
    factor = report['factor']
    for ax, metric in zip(axes[0], PLOTTED, strict=True):
        for k, (name, pred) in enumerate(report['predictors'].items()):
            pts = sorted(pred['points'], key=lambda p: p['axis'])
            x = [p['axis'] for p in pts]
            y = [p[metric]['mean'] for p in pts]
            lo = [p[metric]['low'] if math.isfinite(p[metric]['low']) else p[metric]['mean'] for p in pts]
            hi = [p[metric]['high'] if math.isfinite(p[metric]['high']) else p[metric]['mean'] for p in pts]
            color = colors[k % len(colors)]
            ax.plot(x, y, marker='o', ms=3, color=color, label=name)
            ax.fill_between(x, lo, hi, color=color, alpha=0.2, lw=0)
        if not any(p[metric]['n'] for pred in report['predictors'].values() for p in pred['points']):
            ax.text(0.5, 0.5, 'not measured:\nno segment has\ntraffic elements', ha='center', va='center',
                    transform=ax.transAxes, fontsize=8, color='0.4')
        xs = factor['axis']
        ax.set_xlim(min(xs) - 0.05 * (max(xs) - min(xs) or 1), max(xs) + 0.05 * (max(xs) - min(xs) or 1))
        ax.set_title(metric, fontsize=9)
        ax.set_xlabel(factor['label'], fontsize=8)
        ax.set_ylim(-0.02, 1.02)
        ax.grid(alpha=0.3)
    axes[0][0].legend(fontsize=7)
    fig.suptitle(f'sweep {report["sweep"]}: mean over segments, 95 % t-interval', fontsize=10)
    fig.tight_layout()
    atomic_write_figure(path, fig, dpi=110, metadata={'Software': None})

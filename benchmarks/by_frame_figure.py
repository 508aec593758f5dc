"""Held-out DET_l and recall@3m by the frame's place in its segment's drive, one line per arm (the
mean over its seeds, each seed a dot), from `benchmarks/lane_breakdown.py` JSON reports.

    .venv/bin/python benchmarks/by_frame_figure.py --arm LABEL A.json B.json C.json [--arm ...]
        [--split val] --out FIGURE.png

Frame 0 is where a drive starts (`traffic.ego_start` before the route's first junction); later
frames have the junction closer, then behind the ego.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from simdata.files import atomic_write_figure


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    ap.add_argument('--arm', nargs='+', action='append', required=True, metavar=('LABEL', 'JSON'))
    ap.add_argument('--split', default='val')
    ap.add_argument('--out', type=Path, required=True)
    args = ap.parse_args()
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(10, 3.6))
    for label, *paths in args.arm:
        if not paths:
            ap.error(f'--arm {label}: give at least one JSON report')
        bins = [json.loads(Path(p).read_text())['splits'][args.split]['bins']['frame in segment'] for p in paths]
        frames = sorted(bins[0])
        for ax, key in zip(axes, ('DET_l', 'recall_3m')):
            vals = np.array([[b[f][key] for f in frames] for b in bins])
            x = np.array([int(f) for f in frames])
            line, = ax.plot(x, vals.mean(0), '-o', ms=3, label=f'{label} ({len(paths)} seeds)')
            for v in vals:
                ax.plot(x, v, '.', color=line.get_color(), alpha=0.4, ms=4)
    for ax, name in zip(axes, ('DET_l', 'recall@3m (diagnostic)')):
        ax.set(xlabel='frame in segment (1 Hz; 0 = the drive starts, junction ahead)', ylabel=f'{args.split} {name}',
               ylim=(0, None))
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=7)
    fig.tight_layout()
    atomic_write_figure(args.out, fig, dpi=100, metadata={'Software': None})
    print(f'-> {args.out}')


if __name__ == '__main__':
    main()

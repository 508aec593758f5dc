"""A sheet of BEV panels: a checkpoint's centerlines (red, end points dotted) over the GT (green) for
chosen frames, with the IPM range of the prior (blue) and each frame's recall@3m.

    .venv/bin/python benchmarks/frame_sheet.py --ckpt RUN/last.pt --data DATA [--split val]
        --frames 00001:0 00001:5 ... [--columns 6] [--score-threshold 0.3] --out SHEET.png

A frame is SEGMENT:INDEX, INDEX its place in the segment's drive (0 = the first frame).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from hgeo import diagnostics as dg
from hgeo.train.checkpoint import load_checkpoint
from hgeo.train.config import Config
from simdata.files import atomic_write_figure


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    ap.add_argument('--ckpt', required=True)
    ap.add_argument('--data', required=True)
    ap.add_argument('--split', default='val')
    ap.add_argument('--frames', nargs='+', required=True, metavar='SEGMENT:INDEX')
    ap.add_argument('--columns', type=int, default=6)
    ap.add_argument('--score-threshold', type=float, default=0.3)
    ap.add_argument('--out', type=Path, required=True)
    args = ap.parse_args()
    cfg = Config.from_flat(load_checkpoint(args.ckpt)['config'])
    run = dg.run_model(args.ckpt, args.data, args.split)
    frames = dg.lane_frames(run['gt'], run['submission'], args.split)
    drives = dg.frames_by_segment(frames)
    wanted = []
    for spec in args.frames:
        seg, _, idx = spec.partition(':')
        part = drives.get(seg, [])
        if not idx.isdigit() or int(idx) >= len(part):
            ap.error(f'--frames {spec}: the {args.split} split has {len(part)} frames of segment {seg!r}')
        wanted.append((spec, part[int(idx)]))

    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    (xh, yh), (ix, iy) = cfg.data.bev_range, cfg.data.ipm_range
    cols = min(args.columns, len(wanted))
    rows = -(-len(wanted) // cols)
    fig, axes = plt.subplots(rows, cols, figsize=(2.6 * cols, 4.6 * rows), squeeze=False)
    for ax in axes.ravel()[len(wanted):]:
        ax.axis('off')
    for ax, (spec, f) in zip(axes.ravel(), wanted):
        for g in f['gts']:
            ax.plot(-g[:, 1], g[:, 0], '-', color='tab:green', lw=2.2, alpha=0.55)
        for p, c in zip(f['preds'], f['conf']):
            if c > args.score_threshold:
                ax.plot(-p[:, 1], p[:, 0], '-', color='tab:red', lw=0.9)
                ax.plot(-p[-1, 1], p[-1, 0], '.', color='tab:red', ms=3)
        ax.add_patch(plt.Rectangle((-iy, -ix), 2 * iy, 2 * ix, fill=False, ls=':', color='tab:blue'))
        ax.plot(0, 0, '^', color='k', ms=5)
        minima = dg.min_frechet([f])
        ax.set(xlim=(-yh, yh), ylim=(-xh, xh), aspect='equal', xticks=[], yticks=[])
        ax.set_title(f'{spec}  recall@3m {float(np.mean(minima < dg.MATCH_RADIUS_M)) if len(minima) else 0:.2f}',
                     fontsize=8)
    fig.suptitle(f'{args.ckpt} on {args.split}: GT green, predictions (score > {args.score_threshold:g}) red, '
                 'the prior\'s IPM range blue', fontsize=8)
    fig.tight_layout()
    atomic_write_figure(args.out, fig, dpi=80, metadata={'Software': None})
    print(f'-> {args.out}')


if __name__ == '__main__':
    main()

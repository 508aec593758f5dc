"""Which GT lanes a checkpoint finds, train split against val: recall at 3 m and the median distance
to the nearest prediction, per kind of lane.

    .venv/bin/python benchmarks/lane_breakdown.py --ckpt RUN/last.pt --data DATA [--splits train val]
        [--out OUT.json]

Each GT lane of each split is put in every breakdown, and each bin prints its lane count, recall@3m
and median minimum Fréchet distance (`hgeo.diagnostics.min_frechet`; scores ignored, not an
official metric):

* **family**: the road family of its segment (`segment.json`);
* **in view of the prior**: the fraction of its length inside the IPM range (`data.ipm_range` of the
  checkpoint's config; the prior is zero beyond it, so the rest of the lane is extrapolated);
* **shape**: short (< 30 m) or long, and turning (heading change > 30 degrees) or straight;
* **range ends**: whether it starts or ends on the front (x > 50 m) or back (x < -50 m) edge of
  the BEV range;
* **frame in segment**: the frame's place in its segment's drive (0 = the first frame). The drive
  starts before the route's first junction (`traffic.ego_start`), so later frames have the junction
  closer or behind: a train split of first frames only never shows those;
* **ego start**: where the segment's drive starts (`traffic.ego_start`: metres before the route's
  first junction, negative past it). With one frame per segment (a split made with `--frames 1`)
  this is where the junction is in the frame: ahead, at the ego or behind;
* **segment**: per road network of the split (its frames are one network's), to show how much of
  a split's score one network carries (printed for splits of at most 30 segments).

A bin that the train split fits and val does not is where the model memorises instead of
generalising.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from hgeo import diagnostics as dg
from hgeo.train.checkpoint import load_checkpoint
from hgeo.train.config import Config
from simdata.files import atomic_write_json

SHORT_M = 30.0
TURN_DEG = 30.0
EDGE_X_M = 50.0
#: the `ego start` bins: (label, lower bound in metres before the first junction), in print order
EGO_START_BINS = (('past it, > 50 m', -np.inf), ('past it, 0-50 m', -50.0), ('ahead, 0-20 m', 0.0),
                  ('ahead, >= 20 m', 20.0))
FRAME_KEYS = ('family', 'frame in segment', 'ego start', 'segment')
KEYS = ('family', 'in view of the prior', 'shape', 'range ends', 'frame in segment', 'ego start', 'segment')


def ego_start_bin(ego_start) -> str:
    """The `ego start` bin of a segment's `traffic.ego_start` (m; None: 'unknown')."""
    if ego_start is None:
        return 'unknown'
    return [label for label, low in EGO_START_BINS if float(ego_start) >= low][-1]


def lane_kinds(gt: np.ndarray, ipm_range: tuple[float, float]) -> dict:
    """The bins of one GT lane (n, 3) ego metres."""
    dense = np.concatenate([np.linspace(gt[k], gt[k + 1], 10, endpoint=False) for k in range(len(gt) - 1)] + [gt[-1:]])
    inside = ((np.abs(dense[:, 0]) <= ipm_range[0]) & (np.abs(dense[:, 1]) <= ipm_range[1])).mean()
    steps = np.diff(gt[:, :2], axis=0)
    steps = steps[np.linalg.norm(steps, axis=1) > 1e-6]
    length = float(np.linalg.norm(steps, axis=1).sum())
    turn = 0.0
    if len(steps) >= 2:
        h0, h1 = np.arctan2(steps[0, 1], steps[0, 0]), np.arctan2(steps[-1, 1], steps[-1, 0])
        turn = abs((h1 - h0 + np.pi) % (2 * np.pi) - np.pi) * 180 / np.pi
    view = 'all' if inside > 0.999 else '>= 1/2' if inside >= 0.5 else '> 0' if inside > 0 else 'none'
    shape = f"{'short' if length < SHORT_M else 'long'} {'turning' if turn > TURN_DEG else 'straight'}"
    ends = [name for name, hit in (('starts front', gt[0, 0] > EDGE_X_M), ('ends front', gt[-1, 0] > EDGE_X_M),
                                   ('starts back', gt[0, 0] < -EDGE_X_M), ('ends back', gt[-1, 0] < -EDGE_X_M)) if hit]
    return {'in view of the prior': view, 'shape': shape, 'range ends': ', '.join(ends) or 'inside'}


def breakdown(ckpt, data_root, split: str, ipm_range) -> dict:
    run = dg.run_model(ckpt, data_root, split)
    frames = dg.lane_frames(run['gt'], run['submission'], split)
    family = dg.segment_families(data_root, [f['token'] for f in frames])
    place = {f['token']: f'{k:02d}' for part in dg.frames_by_segment(frames).values() for k, f in enumerate(part)}
    start = dg.segment_param(data_root, [f['token'] for f in frames], ('traffic', 'ego_start'))
    of_frame = {'family': family, 'segment': {f['token']: f['token'][1] for f in frames}, 'frame in segment': place,
                'ego start': {t: ego_start_bin(v) for t, v in start.items()}}
    rows = []
    for f in frames:
        for g, m in zip(f['gts'], dg.min_frechet([f])):
            rows.append({**{key: of_frame[key][f['token']] for key in FRAME_KEYS},
                         **lane_kinds(np.asarray(g), ipm_range), 'min_frechet_m': float(m)})
    out = {}
    for key in KEYS:
        if key in FRAME_KEYS:  # bins of whole frames: `hgeo.diagnostics.by_group`, with their DET_l
            out[key] = {name: {'lanes': b['gt_lanes'], 'recall_3m': b['recall_3m'], 'median_m': b['median_min_frechet_m'],
                               'DET_l': b['DET_l']} for name, b in dg.by_group(frames, of_frame[key]).items()}
            continue
        bins = {}
        for r in rows:
            bins.setdefault(r[key], []).append(r['min_frechet_m'])
        out[key] = {name: {'lanes': len(v), 'recall_3m': dg.recall(np.asarray(v), dg.MATCH_RADIUS_M),
                           'median_m': float(np.median(v))} for name, v in sorted(bins.items())}
    return {'frames': len(frames), 'lanes': len(rows), 'bins': out}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    ap.add_argument('--ckpt', required=True)
    ap.add_argument('--data', required=True)
    ap.add_argument('--splits', nargs='+', default=['train', 'val'])
    ap.add_argument('--out', type=Path)
    args = ap.parse_args()
    cfg = Config.from_flat(load_checkpoint(args.ckpt)['config'])
    ipm_range = tuple(cfg.data.ipm_range)
    report = {'checkpoint': args.ckpt, 'data': args.data, 'ipm_range': ipm_range,
              'splits': {s: breakdown(args.ckpt, args.data, s, ipm_range) for s in args.splits}}
    for key in KEYS:
        names = sorted({n for s in report['splits'].values() for n in s['bins'][key]})
        if key == 'ego start':
            order = [label for label, _ in EGO_START_BINS] + ['unknown']
            names = sorted(names, key=order.index)
        if key == 'segment':  # one row per network of the splits that have few (the JSON has them all)
            few = [s for s in args.splits if len(report['splits'][s]['bins'][key]) <= 30]
            names = sorted({n for s in few for n in report['splits'][s]['bins'][key]})
            if not names:
                continue
        det = key in FRAME_KEYS
        head = ''.join(f"{s + ' lanes':>12}{'recall@3m':>11}{'median':>8}" + (f"{'DET_l':>8}" if det else '')
                       for s in args.splits)
        print(f'\n{key} (IPM range +-{ipm_range[0]:g} x +-{ipm_range[1]:g} m)' if key == 'in view of the prior' else f'\n{key}')
        print(f"{'':<26}{head}")
        for n in names:
            cells = ''
            for s in args.splits:
                b = report['splits'][s]['bins'][key].get(n)
                cells += (f"{b['lanes']:>12}{b['recall_3m']:>11.3f}{b['median_m']:>8.2f}"
                          + (f"{b['DET_l']:>8.3f}" if det else '')) if b else f"{'-':>12}{'':>{27 if det else 19}}"
            print(f'{n:<26}{cells}')
    if args.out:
        atomic_write_json(args.out, report)
        print(f'\n-> {args.out}')


if __name__ == '__main__':
    main()

"""The reference predictors taken apart: how much of their DET_l is the 11-point AP's recall-0 point.

    .venv/bin/python benchmarks/references_decomposed.py --data DATA [--protocol cpu] [--frames 8]
        [--runs RUN/last.pt ...] [--out OUT.json]

For each constant guess (one training frame's lanes copied into every val frame,
`hgeo.experiment.references.constant_predictor`'s source frames), for the nearest-prior guess
(`nearest_prior_predictor`, with the protocol's prior config) and for each checkpoint of `--runs`,
scored on DATA's val split, it prints DET_l, the part of it the recall-0 point gives
(`hgeo.diagnostics.recall_zero_part`), DET_l beyond that point, recall at 3 m and the median
distance from a GT lane to its nearest prediction (`hgeo.diagnostics`; not official metrics).

The references give every copied lane confidence 1, so their ranking is the order of the files:
when the first-ranked lane happens to be a true positive at every threshold, the recall-0 point
alone gives 1 / 11 = 0.091. `DET_l beyond recall 0` and `recall@3m` say whether a predictor finds
lanes at all.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from hgeo import diagnostics as dg
from hgeo.experiment.protocol import load_protocol
from hgeo.experiment.references import (
    CONST_FRAMES,
    constant_sources,
    copied_prediction,
    nearest_prior_predictor,
)
from hgeo.train.evaluate import gt_collection
from hgeo.train.submission import submission
from simdata.files import atomic_write_json


def decomposed(frames: list[dict]) -> dict:
    sc, loc = dg.scoring(frames), dg.localisation(dg.min_frechet(frames))
    return {'DET_l': sc['DET_l'], 'DET_l_recall0': sc['DET_l_recall0'],
            'DET_l_beyond_recall0': sc['DET_l_beyond_recall0'], 'recall_3m': loc['recall']['3m'],
            'median_min_frechet_m': loc['median_min_frechet_m']}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    ap.add_argument('--data', required=True, help='a dataset with train and val splits')
    ap.add_argument('--protocol', default='cpu', help='the protocol whose prior config the nearest prior reads')
    ap.add_argument('--frames', type=int, default=CONST_FRAMES, help='constant-guess source frames tried')
    ap.add_argument('--runs', nargs='*', default=[], help='checkpoints to decompose beside the references')
    ap.add_argument('--out', help='JSON to write')
    args = ap.parse_args()

    src_gt, gt = gt_collection(args.data, 'train'), gt_collection(args.data, 'val')
    rows = []
    for src in constant_sources(src_gt, args.frames):
        sub = submission({t: copied_prediction(src_gt[src]['annotation']) for t in gt}, 'constant')
        rows.append({'what': f'constant {src[1]}/{src[2]}', **decomposed(dg.lane_frames(gt, sub, 'val'))})
    near = nearest_prior_predictor(args.data, load_protocol(args.protocol).config().data)
    results = {tuple(m['token']): copied_prediction(src_gt[tuple(m['source'])]['annotation'], tuple(m['shift_m']))
               for m in near['matches']}
    rows.append({'what': 'nearest prior', **decomposed(dg.lane_frames(gt, submission(results, 'near'), 'val'))})
    for ckpt in args.runs:
        run = dg.run_model(ckpt, args.data, 'val')
        rows.append({'what': str(ckpt), **decomposed(dg.lane_frames(run['gt'], run['submission'], 'val'))})

    print(f'{"predictor":<48} {"DET_l":>7} {"recall0":>8} {"beyond":>7} {"rec@3m":>7} {"median m":>9}')
    for r in rows:
        print(f'{r["what"][-48:]:<48} {r["DET_l"]:7.4f} {r["DET_l_recall0"]:8.4f} {r["DET_l_beyond_recall0"]:7.4f} '
              f'{r["recall_3m"]:7.3f} {r["median_min_frechet_m"]:9.2f}')
    if args.out:
        atomic_write_json(Path(args.out), {'data': str(args.data), 'rows': rows}, indent=2)


if __name__ == '__main__':
    main()

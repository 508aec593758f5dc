"""The constant guess for lane segments: the score a lane-segment model has to beat.

One training frame's lane segments, pedestrian crossings and lane-segment topology
(`-ls.json` GT, `hgeo.train.segment_evaluate.segment_gt`), copied with confidence 1 into every frame
of the scored split (no traffic elements), and scored with `hgeo.metrics.evaluate_lanesegment`;
`frames` training frames spread evenly over the split are tried, and the best (by mAP) is reported
with the median. A model that does not beat it has learnt a fixed layout. `hgeo experiment
references --benchmark lanesegment` writes it to `DATA/references/{split}-lanesegment.json`.
"""

from __future__ import annotations

import json
import statistics
from pathlib import Path

import numpy as np

METRICS = ('AP_ls', 'AP_ped', 'mAP', 'TOP_lsls')
CONST_FRAMES = 8


def copied_segments(annotation: dict) -> dict:
    """A frame's `-ls.json` GT as a prediction: its lane segments (with their line types), its
    pedestrian crossings and `topology_lsls`, confidence 1, no traffic elements."""
    segs = [{'id': i, **{k: np.asarray(s[k], np.float32) for k in ('centerline', 'left_laneline', 'right_laneline')},
             'left_laneline_type': int(s.get('left_laneline_type', 0)),
             'right_laneline_type': int(s.get('right_laneline_type', 0)), 'confidence': 1.0}
            for i, s in enumerate(annotation['lane_segment'])]
    n = len(segs)
    areas = [{'id': n + j, 'category': 1, 'points': np.asarray(a['points'], np.float32), 'confidence': 1.0}
             for j, a in enumerate(a for a in annotation['area'] if int(a['category']) == 1)]
    topo = np.asarray(annotation['topology_lsls'], np.float32).reshape(n, n)
    return {'predictions': {'lane_segment': segs, 'area': areas, 'traffic_element': [], 'topology_lsls': topo,
                            'topology_lste': np.zeros((n, 0), np.float32)}}


def constant_segment_predictor(data_root, frames: int = CONST_FRAMES, split: str = 'val',
                               source_split: str = 'train') -> dict:
    """The lane-segment constant guess (module docstring).

    Returns:
        `{'metrics': {AP_ls, AP_ped, mAP, TOP_lsls} of the best source frame, 'best': {'source': token,
        **metrics}, 'median_mAP', 'frames': k, 'rows': [{'source', **metrics}] per source frame}`.
    """
    from hgeo.metrics import evaluate_lanesegment
    from hgeo.train.segment_evaluate import segment_gt
    from hgeo.train.submission import submission

    source_gt, gt = segment_gt(data_root, source_split), segment_gt(data_root, split)
    tokens = sorted(source_gt)
    picks = [tokens[i] for i in np.linspace(0, len(tokens) - 1, min(frames, len(tokens))).round().astype(int)]
    rows = []
    for src in dict.fromkeys(picks):
        pred = copied_segments(source_gt[src]['annotation'])
        m = evaluate_lanesegment(gt, submission({t: pred for t in gt}, 'constant'), split=split)
        rows.append({'source': list(map(str, src)), **{k: float(m[k]) for k in METRICS}})
    best = max(rows, key=lambda r: r['mAP'])
    return {'metrics': {k: best[k] for k in METRICS}, 'best': best,
            'median_mAP': statistics.median(r['mAP'] for r in rows), 'frames': len(rows), 'rows': rows}


def segment_references_path(data, split: str) -> Path:
    return Path(data) / 'references' / f'{split}-lanesegment.json'


def write_segment_references(protocol, data, split: str = 'val', const_frames: int = CONST_FRAMES) -> dict:
    """The lane-segment constant guess of a protocol split, written to `segment_references_path`.

    Raises:
        ProtocolError: an unknown split, or data that `prepare` has not written from these splits.
    """
    from hgeo.experiment.protocol import SIMDATA_SPLIT, ProtocolError
    from hgeo.experiment.run import check_prepared
    from simdata.files import atomic_write_json

    if split not in SIMDATA_SPLIT or split == 'train':
        raise ProtocolError(f'--split: expected one of {", ".join(s for s in SIMDATA_SPLIT if s != "train")}, '
                            f'got {split!r}')
    check_prepared(protocol, Path(data))
    record = {'protocol': protocol.name, 'split': split, 'simdata_split': SIMDATA_SPLIT[split],
              'references': {'constant': constant_segment_predictor(data, const_frames, SIMDATA_SPLIT[split])}}
    atomic_write_json(segment_references_path(data, split), record, indent=1)
    return json.loads(json.dumps(record))


def summary_line(name: str, ref: dict) -> str:
    m = ref['metrics']
    return (f'{name}: AP_ls {m["AP_ls"]:.4f} AP_ped {m["AP_ped"]:.4f} mAP {m["mAP"]:.4f} TOP_lsls {m["TOP_lsls"]:.4f} '
            f'(best of {ref["frames"]} training frames, median mAP {ref["median_mAP"]:.4f})')

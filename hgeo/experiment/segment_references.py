"""The constant guess for lane segments: the score a lane-segment model has to beat.

One training frame's lane segments, pedestrian crossings and lane-segment topology
(`-ls.json` GT, `hgeo.train.segment_evaluate.segment_gt`), copied with confidence 1 into every frame
of the scored split (no traffic elements), and scored with `hgeo.metrics.evaluate_lanesegment`;
`frames` training frames spread evenly over the split are tried, and the best (by mAP) is reported
with the median. A model that does not beat it has learnt a fixed layout. `hgeo experiment
references --benchmark lanesegment` writes it to `DATA/references/{split}-lanesegment.json`.

The vector-map benchmark's constant guess (`benchmark = "vectormap"`, `--benchmark vectormap`) is the
same with one training frame's map elements (the scorer's GT elements as a `vectors` prediction,
`hgeo.metrics.oracle.oracle_submission`), scored with `hgeo.metrics.evaluate_vectormap`, written to
`DATA/references/{split}-vectormap.json`.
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
                               source_split: str = 'train', benchmark: str = 'lanesegment') -> dict:
    """The lane-segment (or, with `benchmark = "vectormap"`, vector-map) constant guess (module docstring).

    Returns:
        `{'metrics': {AP_ls, AP_ped, mAP, TOP_lsls} (vector map: AP_ped, AP_div, AP_boun, mAP) of the best
        source frame, 'best': {'source': token, **metrics}, 'median_mAP', 'frames': k, 'rows': [{'source',
        **metrics}] per source frame}`.
    """
    from hgeo.experiment.tasks import METRICS as TASK_METRICS
    from hgeo.metrics import evaluate_lanesegment, evaluate_vectormap
    from hgeo.metrics.oracle import oracle_submission
    from hgeo.train.segment_evaluate import segment_gt
    from hgeo.train.submission import submission

    source_gt, gt = segment_gt(data_root, source_split), segment_gt(data_root, split)
    tokens = sorted(source_gt)
    picks = [tokens[i] for i in np.linspace(0, len(tokens) - 1, min(frames, len(tokens))).round().astype(int)]
    names = TASK_METRICS[benchmark]
    if benchmark == 'vectormap':
        vectors = oracle_submission({t: source_gt[t] for t in dict.fromkeys(picks)}, 'vectormap')['results']
    rows = []
    for src in dict.fromkeys(picks):
        if benchmark == 'vectormap':
            m = evaluate_vectormap(gt, submission({t: vectors[src] for t in gt}, 'constant'), split=split)
        else:
            pred = copied_segments(source_gt[src]['annotation'])
            m = evaluate_lanesegment(gt, submission({t: pred for t in gt}, 'constant'), split=split)
        rows.append({'source': list(map(str, src)), **{k: float(m[k]) for k in names}})
    best = max(rows, key=lambda r: r['mAP'])
    return {'metrics': {k: best[k] for k in names}, 'best': best,
            'median_mAP': statistics.median(r['mAP'] for r in rows), 'frames': len(rows), 'rows': rows}


def segment_references_path(data, split: str, benchmark: str = 'lanesegment') -> Path:
    return Path(data) / 'references' / f'{split}-{benchmark}.json'


def write_segment_references(protocol, data, split: str = 'val', const_frames: int = CONST_FRAMES,
                             benchmark: str = 'lanesegment') -> dict:
    """The lane-segment (or vector-map) constant guess of a protocol split, written to `segment_references_path`.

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
              'references': {'constant': constant_segment_predictor(data, const_frames, SIMDATA_SPLIT[split],
                                                                    benchmark=benchmark)}}
    atomic_write_json(segment_references_path(data, split, benchmark), record, indent=1)
    return json.loads(json.dumps(record))


def summary_line(name: str, ref: dict) -> str:
    m = ref['metrics']
    if 'AP_div' in m:
        return (f'{name}: ' + ' '.join(f'{k} {v:.4f}' for k, v in m.items())
                + f' (best of {ref["frames"]} training frames, median mAP {ref["median_mAP"]:.4f})')
    return (f'{name}: AP_ls {m["AP_ls"]:.4f} AP_ped {m["AP_ped"]:.4f} mAP {m["mAP"]:.4f} TOP_lsls {m["TOP_lsls"]:.4f} '
            f'(best of {ref["frames"]} training frames, median mAP {ref["median_mAP"]:.4f})')

"""Load OpenLane-V2 ground truth (collected .pkl or dataset directory) and submissions.

GT comes back as `{token: frame}` with `token = (split, segment_id, timestamp)` and
`frame['annotation']` holding numpy arrays, the way the devkit's collector
writes them: lane and box points float32, topology int8. For a dataset
directory the centerline points are subsampled with `point_interval`
(default 20, what the val/test collection keeps: 11 of 201 points); the
lane-segment files are used as they are (their curves are already resampled).

Pickles are read with `simdata.safe_pickle` (data only, no code), a submission file only up to
`limits.LIMITS.max_file_bytes`; the split names, segment ids and frame names of a
`data_dict_*.json` are checked (`simdata.safe_paths`) before they become paths.
"""

from __future__ import annotations

import glob
import json
import os

import numpy as np

from simdata import safe_pickle
from simdata.safe_paths import UnsafePathError, check_name

from .limits import LIMITS


class GroundTruthError(ValueError):
    """Unreadable or malformed ground truth; the message names the file or token and field."""


def _load_pickle(path: str, what: str, max_bytes: int | None = None):
    try:
        return safe_pickle.load(path, what, max_bytes)
    except FileNotFoundError:
        raise GroundTruthError(f'{what} file not found: {path}') from None
    except IsADirectoryError:
        raise GroundTruthError(f'{what} {path} is a directory, expected a .pkl file') from None
    except OSError as e:
        raise GroundTruthError(f'cannot read {what} pickle {path}: {e.strerror or e}') from None
    except ValueError as e:  # one line naming the file: too large, a refused global, or not a pickle
        raise GroundTruthError(str(e)) from None


def load_submission(source) -> dict:
    """Load a submission pickle (or pass a dict through).

    Args:
        source: path to a `.pkl` written with `pickle.dump`, or the dict itself.

    Returns:
        The submission dict (validate it with `check_submission`).

    Raises:
        GroundTruthError: when the file cannot be read, is larger than `LIMITS.max_file_bytes`,
            or names a global `safe_pickle` refuses (the CLI reports it as a bad file).
    """
    if isinstance(source, dict):
        return source
    return _load_pickle(os.fspath(source), 'prediction', LIMITS.max_file_bytes)


def value_budget(source) -> int | None:
    """The most numbers the submission ``source`` may hold (`SubmissionLimits.value_budget`)."""
    return LIMITS.value_budget(source)


def _frame_from_json(path: str, point_interval: int, lanesegment: bool) -> dict:
    try:
        with open(path) as f:
            frame = json.load(f)
    except (OSError, ValueError) as e:
        raise GroundTruthError(f'cannot read GT frame {path}: {e}') from None
    ann = frame.get('annotation')
    if not isinstance(ann, dict):
        raise GroundTruthError(f'{path}: no annotation')
    try:
        if lanesegment:
            for seg in ann['lane_segment']:
                for key in ('centerline', 'left_laneline', 'right_laneline'):
                    seg[key] = np.array(seg[key], dtype=np.float32)
            for area in ann['area']:
                area['points'] = np.array(area['points'], dtype=np.float32)
            topo = ('topology_lsls', 'topology_lste')
        else:
            for lane in ann['lane_centerline']:
                lane['points'] = np.array(lane['points'][::point_interval], dtype=np.float32)
            topo = ('topology_lclc', 'topology_lcte')
        for te in ann['traffic_element']:
            te['points'] = np.array(te['points'], dtype=np.float32)
        for key in topo:
            ann[key] = np.array(ann[key], dtype=np.int8)
    except (KeyError, TypeError, ValueError) as e:
        raise GroundTruthError(f'{path}: malformed annotation ({type(e).__name__}: {e})') from None
    return {'annotation': ann}


def data_dict_of(root: str, subset: str = '') -> str:
    """The ``data_dict_{subset}.json`` of dataset directory ``root``: of ``subset``, or the only one there.

    Raises:
        GroundTruthError: none there, not that subset's, or several and no ``subset`` (one line).
    """
    dicts = sorted(glob.glob(os.path.join(root, 'data_dict_*.json')))
    names = [os.path.basename(d)[len('data_dict_'):-len('.json')] for d in dicts]
    if subset:
        if subset not in names:
            raise GroundTruthError(f'{root} has no data_dict_{subset}.json (subsets there: '
                                   f'{", ".join(names) or "none"})')
        return dicts[names.index(subset)]
    if len(dicts) != 1:
        if not dicts:
            raise GroundTruthError(f'{root} has no data_dict_*.json (expected a dataset in the OpenLane-V2 layout)')
        raise GroundTruthError(f'{root} holds the index of several subsets ({", ".join(names)}): pick one with '
                               '--subset')
    return dicts[0]


def _load_directory(root: str, benchmark: str, point_interval: int, split: str | None, subset: str = '') -> dict:
    dicts = [data_dict_of(root, subset)]
    try:
        with open(dicts[0]) as f:
            index = json.load(f)
    except (OSError, ValueError) as e:
        raise GroundTruthError(f'cannot read {dicts[0]}: {e}') from None
    lanesegment = benchmark != 'centerline'
    out = {}
    if not isinstance(index, dict):
        raise GroundTruthError(f'{dicts[0]}: expected {{split: {{segment_id: ["<ts>.json", ...]}}}}')
    if split is not None and split not in index:
        raise GroundTruthError(f'split {split!r} not in {dicts[0]} (it has {sorted(index)})')
    for name_split, segments in index.items():
        if split is not None and name_split != split:
            continue
        if not isinstance(segments, dict):
            raise GroundTruthError(f'{dicts[0]}: split {name_split!r}: expected {{segment_id: [frame files]}}')
        for segment_id, timestamps in segments.items():
            if not isinstance(timestamps, list):
                raise GroundTruthError(f'{dicts[0]}: {name_split}.{segment_id}: expected a list of frame files')
            for name in timestamps:
                ts = str(name).split('.')[0]
                try:
                    check_name(name_split, 'split name', dicts[0])
                    check_name(segment_id, 'segment id', dicts[0])
                    check_name(ts, 'frame name', dicts[0])
                except UnsafePathError as e:
                    raise GroundTruthError(str(e)) from None
                suffix = '-ls.json' if lanesegment else '.json'
                path = os.path.join(root, name_split, segment_id, 'info', ts + suffix)
                out[(name_split, segment_id, ts)] = _frame_from_json(path, point_interval, lanesegment)
    return out


def _token_split(token):
    return token[0] if isinstance(token, tuple) and token and isinstance(token[0], str) else None


def load_ground_truth(source, benchmark: str = 'centerline', point_interval: int = 20,
                      split: str | None = None) -> dict:
    """Load GT as `{token: frame}`.

    Args:
        source: collected `.pkl` path, dataset directory (the one subset whose `data_dict_*.json` it
            holds), a dataset directory's `data_dict_{subset}.json` (that subset, where it holds several),
            or an already loaded dict.
        benchmark: 'centerline' reads `{ts}.json`; 'lanesegment'/'vectormap' read `{ts}-ls.json`.
        point_interval: centerline subsampling for a directory (20 = the val/test collection).
        split: keep only the frames of this split (token[0], e.g. 'val'); None keeps all.

    Returns:
        dict token -> frame with `frame['annotation']`.

    Raises:
        GroundTruthError: unreadable file or directory, a directory of several subsets, or no frame of `split`.
    """
    if isinstance(source, dict):
        gt = source
    else:
        path = os.fspath(source)
        name = os.path.basename(path)
        if os.path.isdir(path):
            gt = _load_directory(path, benchmark, point_interval, split)
        elif name.startswith('data_dict_') and name.endswith('.json'):  # one subset's index of a directory
            gt = _load_directory(os.path.dirname(path) or '.', benchmark, point_interval, split,
                                 name[len('data_dict_'):-len('.json')])
        else:
            gt = _load_pickle(path, 'GT')
    if not isinstance(gt, dict):
        raise GroundTruthError(f'GT must be a dict of frames, got {type(gt).__name__}')
    if split is not None:
        kept = {t: f for t, f in gt.items() if _token_split(t) == split}
        if not kept:
            have = sorted({str(_token_split(t)) for t in gt})
            raise GroundTruthError(f'GT has no frame of split {split!r} (splits: {have})')
        gt = kept
    return gt


def submission_split(submission) -> str | None:
    """The split every token of a submission shares (token[0]), or None (mixed, empty, or not a dict)."""
    results = submission.get('results') if isinstance(submission, dict) else None
    if not isinstance(results, dict) or not results:
        return None
    splits = {_token_split(t) for t in results}
    return splits.pop() if len(splits) == 1 else None


def load_pair(gt, pred, benchmark: str, point_interval: int = 20, split: str | None = 'auto'):
    """Load a submission and the GT it is scored against.

    Args:
        gt, pred: as `load_ground_truth` / `load_submission` take them.
        benchmark, point_interval: as `load_ground_truth`.
        split: 'auto' (default) scores the split that all submission tokens share, or every
            split when they do not share one; None scores every split; a name scores that split.

    Returns:
        (gt dict, submission dict).
    """
    submission = load_submission(pred)
    if split == 'auto':
        split = submission_split(submission)
    return load_ground_truth(gt, benchmark, point_interval, split), submission


def _ann(gt: dict, token, keys: tuple) -> dict:
    frame = gt[token]
    ann = frame.get('annotation') if isinstance(frame, dict) else None
    if not isinstance(ann, dict):
        raise GroundTruthError(f'GT {token}: no annotation')
    for key in keys:
        if key not in ann:
            raise GroundTruthError(f'GT {token}/annotation/{key}: missing')
    return ann


def _topology(ann: dict, key: str, shape: tuple, token) -> np.ndarray:
    arr = np.asarray(ann[key])
    if arr.size == 0 and 0 in shape:
        return np.zeros(shape, dtype=np.int8)
    if arr.shape != shape:
        raise GroundTruthError(f'GT {token}/annotation/{key}: expected shape {shape}, got {arr.shape}')
    return arr


def _gt_points(value, token, field: str, dims: tuple) -> np.ndarray:
    arr = np.asarray(value)
    if arr.ndim != 2 or arr.shape[0] < 1 or arr.shape[1] not in dims:
        raise GroundTruthError(f'GT {token}/annotation/{field}: bad shape {arr.shape}')
    return arr


def _gt_traffic_elements(ann: dict, token) -> dict:
    tes = ann['traffic_element']
    boxes = [_gt_points(t['points'], token, f'traffic_element[{i}].points', (2,)) for i, t in enumerate(tes)]
    return {
        'te_boxes': np.array(boxes, dtype=np.float64).reshape(-1, 2, 2),
        'te_attr': np.array([t['attribute'] for t in tes], dtype=np.int64),
        'te_float32': np.array([np.asarray(t['points']).dtype == np.float32 for t in tes], dtype=bool),
    }


def _guarded(build):
    def wrapper(gt: dict, token) -> dict:
        try:
            return build(gt, token)
        except GroundTruthError:
            raise
        except (KeyError, TypeError, ValueError, IndexError) as e:
            raise GroundTruthError(f'GT {token}: malformed annotation ({type(e).__name__}: {e})') from None
    wrapper.__doc__ = build.__doc__
    return wrapper


@_guarded
def centerline_gt(gt: dict, token) -> dict:
    """Normalized centerline GT of one frame: lanes, te_boxes, te_attr, topology_lclc, topology_lcte."""
    ann = _ann(gt, token, ('lane_centerline', 'traffic_element', 'topology_lclc', 'topology_lcte'))
    out = _gt_traffic_elements(ann, token)
    out['lanes'] = [_gt_points(x['points'], token, f'lane_centerline[{i}].points', (3,))
                    for i, x in enumerate(ann['lane_centerline'])]
    n, k = len(out['lanes']), len(out['te_attr'])
    out['topology_lclc'] = _topology(ann, 'topology_lclc', (n, n), token)
    out['topology_lcte'] = _topology(ann, 'topology_lcte', (n, k), token)
    return out


@_guarded
def lanesegment_gt(gt: dict, token) -> dict:
    """Normalized lane-segment GT of one frame: segments, areas, area_cat, te_*, topology_lsls/lste."""
    ann = _ann(gt, token, ('lane_segment', 'area', 'traffic_element', 'topology_lsls', 'topology_lste'))
    out = _gt_traffic_elements(ann, token)
    out['segments'] = [
        {k: _gt_points(s[k], token, f'lane_segment[{i}].{k}', (3,)) for k in ('centerline', 'left_laneline', 'right_laneline')}
        for i, s in enumerate(ann['lane_segment'])
    ]
    out['segment_types'] = [(s.get('left_laneline_type', 0), s.get('right_laneline_type', 0)) for s in ann['lane_segment']]
    out['areas'] = [_gt_points(a['points'], token, f'area[{i}].points', (3,)) for i, a in enumerate(ann['area'])]
    out['area_cat'] = np.array([a['category'] for a in ann['area']], dtype=np.int64)
    n, k = len(out['segments']), len(out['te_attr'])
    out['topology_lsls'] = _topology(ann, 'topology_lsls', (n, n), token)
    out['topology_lste'] = _topology(ann, 'topology_lste', (n, k), token)
    return out

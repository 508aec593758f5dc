"""Score parity cases with the official OpenLane-V2 devkit (openlanev2==2.1.0).

Run by path by `hgeo.metrics.devkit_parity.run_devkit` under the devkit's own interpreter
(Python 3.8, numpy 1.23; see `make devkit`); it must stay Python 3.8 compatible
and import nothing from this project.

    python -I devkit_eval.py MANIFEST.json OUT.json

MANIFEST is a JSON list of {"id", "benchmark": "centerline"|"lanesegment",
"gt": path, "pred": path, "argsort": "default"|"stable"}; with "stable", every
default-kind `np.argsort` the devkit makes is run with kind='stable', so that
equal confidences keep index order (`devkit_parity.stable_argsort` does the same to
ours). OUT receives a JSON list of {"id", "metrics", "seconds", "frames"} (or
{"id", "error"}), where "seconds" times the devkit's `evaluate()` alone (pickles
already loaded). The centerline F-score (not an
OpenLane-V2 Score component, and not implemented by hgeo.metrics) is stubbed
out unless --with-fscore is given.

Metric names are mapped to hgeo.metrics': for the lane-segment benchmark
DET_l -> AP_ls, TOP_ll -> TOP_lsls, TOP_lt -> TOP_lste, score -> UniScore, and
AP_ped (LaneSegNet's pedestrian-crossing AP, not reported by the devkit) is
computed with the devkit's own distance and AP functions.
"""

import importlib
import json
import pickle
import sys
import time
import warnings

import numpy as np


def _numpy2_pickle_shim():
    """Let numpy 1.23 load pickles written by numpy 2 (which name `numpy._core.*`)."""
    import numpy.core
    import numpy.core.multiarray
    import numpy.core.numeric
    sys.modules.setdefault('numpy._core', numpy.core)
    sys.modules.setdefault('numpy._core.multiarray', numpy.core.multiarray)
    sys.modules.setdefault('numpy._core.numeric', numpy.core.numeric)


def _load(path):
    with open(path, 'rb') as f:
        return pickle.load(f)


def _centerline(gt, pred, with_fscore):
    ev = importlib.import_module('openlanev2.centerline.evaluation.evaluate')
    if not with_fscore:
        ev.f1.bench_one_submit = lambda gts, preds: float('nan')
    start = time.perf_counter()
    out = ev.evaluate(gt, pred, verbose=False)
    seconds = time.perf_counter() - start
    score = out['OpenLane-V2 Score']
    metrics = {k: float(score[k]) for k in ('DET_l', 'DET_t', 'TOP_ll', 'TOP_lt')}
    metrics['OLS'] = float(score['score'])
    return metrics, seconds


def _ap_ped(gt, pred):
    ev = importlib.import_module('openlanev2.lanesegment.evaluation.evaluate')
    from openlanev2.lanesegment.evaluation.distance import area_distance, pairwise
    gts = {t: gt[t]['annotation'] for t in gt}
    preds = {t: pred['results'][t]['predictions'] for t in gt}
    dist = {t: pairwise(gts[t]['area'], preds[t]['area'], area_distance) for t in gts}
    return float(ev._mAP_over_threshold(
        gts=gts, preds=preds, distance_matrices=dist, distance_thresholds=ev.THRESHOLDS_AREA,
        object_type='area', filter=lambda x: x['category'] == 1, inject=False).mean())


def _lanesegment(gt, pred):
    ev = importlib.import_module('openlanev2.lanesegment.evaluation.evaluate')
    ap_ped = _ap_ped(gt, _load_copy(pred))
    start = time.perf_counter()
    out = ev.evaluate(gt, pred, verbose=False)
    seconds = time.perf_counter() - start
    score = out['OpenLane-V2 UniScore']
    metrics = {
        'AP_ls': float(score['DET_l']), 'AP_ped': ap_ped,
        'mAP': float((np.float32(score['DET_l']) + np.float32(ap_ped)) / 2),  # LaneSegNet: mean of the float32 APs
        'TOP_lsls': float(score['TOP_ll']), 'DET_a': float(score['DET_a']), 'DET_t': float(score['DET_t']),
        'TOP_lste': float(score['TOP_lt']), 'UniScore': float(score['score']),
    }
    return metrics, seconds


def _load_copy(obj):
    return pickle.loads(pickle.dumps(obj))


def _stable_argsort():
    """Make every default-kind np.argsort stable (ties keep index order), as `devkit_parity` does for ours."""
    original = np.argsort

    def argsort(a, axis=-1, kind=None, order=None):
        return original(a, axis=axis, kind='stable' if kind is None else kind, order=order)
    return original, argsort


def main(argv):
    with_fscore = '--with-fscore' in argv
    args = [a for a in argv if not a.startswith('--')]
    manifest, out_path = args
    with open(manifest) as f:
        cases = json.load(f)
    results = []
    warnings.simplefilter('ignore')
    for case in cases:
        try:
            gt, pred = _load(case['gt']), _load(case['pred'])
            original, stable = _stable_argsort()
            if case.get('argsort') == 'stable':
                np.argsort = stable
            try:
                if case['benchmark'] == 'centerline':
                    metrics, seconds = _centerline(gt, pred, with_fscore)
                else:
                    metrics, seconds = _lanesegment(gt, pred)
            finally:
                np.argsort = original
            results.append({'id': case['id'], 'metrics': metrics, 'seconds': seconds, 'frames': len(gt)})
        except Exception as e:  # noqa: BLE001 -- reported per case, the caller decides
            results.append({'id': case['id'], 'error': f'{type(e).__name__}: {e}'})
    with open(out_path, 'w') as f:
        json.dump(results, f)
    return 0


if __name__ == '__main__':
    np.seterr(all='ignore')
    _numpy2_pickle_shim()
    sys.exit(main(sys.argv[1:]))

"""Parity of `hgeo.metrics` with the official OpenLane-V2 devkit (openlanev2==2.1.0).

`score_cases` scores `parity_cases.Case` s with `hgeo.metrics` in-process and with the devkit in
subprocesses of the devkit's own interpreter (Python 3.8, numpy 1.23; `make devkit`), which run
`hgeo/metrics/devkit_eval.py` on pickles in the official formats. `worst_differences` and
`parity_ok` read the comparison; `benchmarks/devkit_parity.py` prints it with the timings.

Tie order. Where confidences are equal, the devkit's result can depend on the order `np.argsort`
(default, unstable kind) puts equal keys in, and that order differs between numpy 1.23 and numpy 2.x
(SIMD sorts); see docs/metrics.md. Every case (timing cases aside) is therefore also scored by
`hgeo.metrics` with the ties of every default-kind argsort broken in several other orders. A case
whose metrics change is "tie-order dependent": it is compared with both evaluators' default-kind
argsorts made stable (`stable_argsort`, and ``"argsort": "stable"`` for the devkit), and its
default-order devkit scores are kept for information.
"""

from __future__ import annotations

import contextlib
import json
import os
import pickle
import subprocess
import time
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from hgeo.metrics.centerline import evaluate_centerline
from hgeo.metrics.lanesegment import evaluate_lanesegment
from hgeo.metrics.parity_cases import Case

CENTERLINE_KEYS = ('DET_l', 'DET_t', 'TOP_ll', 'TOP_lt', 'OLS')
LANESEG_KEYS = ('AP_ls', 'AP_ped', 'mAP', 'TOP_lsls', 'DET_a', 'DET_t', 'TOP_lste', 'UniScore')
METRIC_KEYS = {'centerline': CENTERLINE_KEYS, 'lanesegment': LANESEG_KEYS}
TIE_VARIANTS = 4
#: the devkit-side script, run by path under the devkit's interpreter (imports nothing of hgeo)
DEVKIT_EVAL = os.path.join(os.path.dirname(os.path.abspath(__file__)), 'devkit_eval.py')


# ------------------------------------------------------------------ ours

def ours(benchmark: str, gt: dict, sub: dict) -> dict:
    """``{metric: value}`` of `hgeo.metrics` under the devkit's names (`METRIC_KEYS`)."""
    if benchmark == 'centerline':
        return evaluate_centerline(gt, sub)
    out = evaluate_lanesegment(gt, sub)
    return {k: out[k] for k in LANESEG_KEYS}


@contextlib.contextmanager
def tie_order(seed: int):
    """Break the ties of every default-kind 1-D `np.argsort` in another order (seed 0: reversed)."""
    original = np.argsort
    rng = np.random.default_rng(seed)

    def argsort(a, axis=-1, kind=None, order=None, **kw):
        arr = np.asarray(a)
        if kind is not None or order is not None or kw or arr.ndim != 1:
            return original(a, axis=axis, kind=kind, order=order, **kw)
        second = np.arange(len(arr))[::-1] if seed == 0 else rng.permutation(len(arr))
        return np.lexsort((second, arr))

    np.argsort = argsort
    try:
        yield
    finally:
        np.argsort = original


@contextlib.contextmanager
def stable_argsort():
    """Every default-kind `np.argsort` stable (`devkit_eval.py` does the same to the devkit)."""
    original = np.argsort

    def argsort(a, axis=-1, kind=None, order=None, **kw):
        return original(a, axis=axis, kind='stable' if kind is None else kind, order=order, **kw)

    np.argsort = argsort
    try:
        yield
    finally:
        np.argsort = original


def tie_dependent(benchmark: str, gt: dict, sub: dict, base: dict) -> bool:
    """Whether other tie orders of the default-kind argsorts change any metric of ``base`` (ours)."""
    for v in range(TIE_VARIANTS):
        with tie_order(v):
            other = ours(benchmark, gt, sub)
        if any(abs(other[k] - base[k]) > 1e-12 for k in base):
            return True
    return False


def has_ties(sub: dict) -> bool:
    """Whether equal confidences occur among the predictions the devkit pools for one AP."""
    preds = [r['predictions'] for r in sub['results'].values()]
    for key in ('lane_centerline', 'lane_segment', 'area', 'traffic_element'):
        conf = [float(x['confidence']) for p in preds for x in p.get(key, [])]
        if len(set(conf)) < len(conf):
            return True
    return False


# ------------------------------------------------------------------ devkit

class DevkitJob(NamedTuple):
    """One evaluation by the devkit: GT and submission pickles, ``argsort`` ``default`` or ``stable``."""

    id: str
    benchmark: str
    gt_path: str
    pred_path: str
    argsort: str = 'default'


def run_devkit(python: str, jobs: list[DevkitJob], workdir: str, processes: int = 1) -> dict[str, dict]:
    """Score ``jobs`` with the devkit in ``processes`` subprocesses of ``python`` (one thread each).

    Returns:
        ``{job id: {"metrics", "seconds", "frames"} or {"error"}}``; ``seconds`` times the
        devkit's ``evaluate()`` alone (see `devkit_eval.py`).

    Raises:
        RuntimeError: a devkit process exited with an error (not a per-job error).
    """
    chunks = [jobs[i::processes] for i in range(processes) if jobs[i::processes]]
    env = dict(os.environ, OMP_NUM_THREADS='1', OPENBLAS_NUM_THREADS='1', MKL_NUM_THREADS='1')
    running = []
    for i, chunk in enumerate(chunks):
        manifest = os.path.join(workdir, f'manifest{i}.json')
        out = os.path.join(workdir, f'devkit{i}.json')
        with open(manifest, 'w') as f:
            json.dump([{'id': j.id, 'benchmark': j.benchmark, 'gt': j.gt_path, 'pred': j.pred_path,
                        'argsort': j.argsort} for j in chunk], f)
        # -I: the interpreter's own packages only (no PYTHONPATH, not this folder's modules)
        running.append((subprocess.Popen([python, '-I', DEVKIT_EVAL, manifest, out], env=env,
                                         stdout=subprocess.DEVNULL), out))
    results = {}
    for proc, out in running:
        if proc.wait() != 0:
            raise RuntimeError(f'devkit evaluation ({python} {DEVKIT_EVAL}) failed with status {proc.returncode}')
        with open(out) as f:
            results.update({r['id']: r for r in json.load(f)})
    return results


# ------------------------------------------------------------------ both

@dataclass
class ScoredCase:
    """A case scored by both evaluators.

    Attributes:
        case: the `Case`.
        ours: `ours` with numpy's default argsorts.
        seconds: the time of `ours` (best of three for a timing case).
        dependent: tie-order dependent (`tie_dependent`); then ``ours_stable`` and
            ``devkit_stable`` (both with stable argsorts) are the compared pair.
        ties: equal confidences among pooled predictions (`has_ties`).
        ours_stable: `ours` under `stable_argsort` (dependent cases only, else None).
        devkit: the devkit's result with default argsorts (`run_devkit`'s dict), None if not run.
        devkit_stable: likewise with stable argsorts (dependent cases only).
    """

    case: Case
    ours: dict
    seconds: float
    dependent: bool
    ties: bool
    ours_stable: dict | None = None
    devkit: dict | None = None
    devkit_stable: dict | None = None

    @property
    def frames(self) -> int:
        return len(self.case.gt)

    @property
    def errors(self) -> list[str]:
        """The devkit's per-job errors."""
        return [r['error'] for r in (self.devkit, self.devkit_stable) if r and 'error' in r]

    def compared(self) -> tuple[dict, dict] | None:
        """(ours, devkit metrics) of the parity comparison; None where the devkit gave no metrics."""
        ours_m, dev = (self.ours_stable, self.devkit_stable) if self.dependent else (self.ours, self.devkit)
        if not dev or 'metrics' not in dev:
            return None
        return ours_m, dev['metrics']


def _timed(case: Case) -> tuple[dict, float]:
    best = None
    for _ in range(3 if case.timing else 1):
        start = time.perf_counter()
        res = ours(case.benchmark, case.gt, case.submission)
        sec = time.perf_counter() - start
        best = sec if best is None else min(best, sec)
    return res, best


def _dump(obj, path: str) -> None:
    with open(path, 'wb') as f:
        pickle.dump(obj, f)


def score_ours(case: Case) -> ScoredCase:
    """The `hgeo.metrics` side of one case: timed, checked for tie-order dependence."""
    res, sec = _timed(case)
    dependent = not case.timing and tie_dependent(case.benchmark, case.gt, case.submission, res)
    stable = None
    if dependent:
        with stable_argsort():
            stable = ours(case.benchmark, case.gt, case.submission)
    return ScoredCase(case, res, sec, dependent, has_ties(case.submission), ours_stable=stable)


def score_cases(cases: list[Case], devkit_python: str, workdir: str, processes: int = 1) -> list[ScoredCase]:
    """Score ``cases`` with `hgeo.metrics` here and with the devkit (``devkit_python``, ``processes``
    subprocesses); the pickles the devkit reads are written into ``workdir``."""
    scored, jobs = [], []
    for case in cases:
        s = score_ours(case)
        gp, pp = os.path.join(workdir, case.id + '-gt.pkl'), os.path.join(workdir, case.id + '-pred.pkl')
        _dump(case.gt, gp)
        _dump(case.submission, pp)
        jobs.append(DevkitJob(case.id, case.benchmark, gp, pp, 'default'))
        if s.dependent:
            jobs.append(DevkitJob(case.id + '#stable', case.benchmark, gp, pp, 'stable'))
        scored.append(s)
    dev = run_devkit(devkit_python, jobs, workdir, processes)
    for s in scored:
        s.devkit = dev.get(s.case.id)
        s.devkit_stable = dev.get(s.case.id + '#stable')
    return scored


def worst_differences(scored: list[ScoredCase]) -> dict[str, tuple[float, str]]:
    """``{metric: (max |ours - devkit| over the compared cases, the label of the worst case)}``."""
    worst: dict[str, tuple[float, str]] = {}
    for s in scored:
        pair = s.compared()
        if pair is None:
            continue
        mine, dev = pair
        for k in METRIC_KEYS[s.case.benchmark]:
            if k in mine and k in dev:
                diff = abs(mine[k] - dev[k])
                if k not in worst or diff > worst[k][0]:
                    worst[k] = (diff, s.case.label)
    return worst


def parity_ok(scored: list[ScoredCase], tolerance: float = 1e-6) -> bool:
    """No devkit error, and every compared metric within ``tolerance``."""
    if any(s.errors for s in scored):
        return False
    return all(d <= tolerance for d, _ in worst_differences(scored).values())

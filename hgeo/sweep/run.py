"""`hgeo sweep run`: every predictor scored on every value's set, finished scores reused.

    OUT/scores/<predictor>/v<i>.json     value i: the pooled metrics and each segment's, with the key
                                         they were made under (written last, atomically)
    OUT/scores/<predictor>/v<i>-eval.*   a checkpoint's `hgeo eval` metrics and submission
    OUT/<sweep>.json, OUT/<sweep>.png    the curves (`report`, `hgeo.sweep.plot`)

A predictor is a checkpoint (`hgeo.train.evaluate.evaluate`, the evaluation of `hgeo eval`) or the
oracle (`hgeo.metrics.oracle.oracle_submission`, the ground truth as a submission, `hgeo oracle`).
A score is reused while its key is unchanged: the sha256 of the checkpoint file (or "oracle"), of
the set's `manifest.json`, the evaluation settings and `SCORE_VERSION`. Each point of a curve is the
mean over the set's segments (each with its own segment seed) of that segment's metric, with the
95 % t-interval of `hgeo.experiment.stats.t_interval`; the pooled metric over all frames is stored
beside it. A segment with no traffic element in its ground truth has no DET_t, TOP_lt or OLS
(`TE_METRICS`).
"""

from __future__ import annotations

import hashlib
import json
import math
import pickle
from dataclasses import dataclass
from pathlib import Path

from hgeo.experiment.stats import t_interval
from hgeo.sweep.prepare import SPLIT, check_prepared
from hgeo.sweep.sweepfile import DROP_ORDER, Sweep, SweepError
from simdata.files import atomic_write_json, sha256_file

METRICS = ('DET_l', 'TOP_ll', 'DET_t', 'TOP_lt', 'OLS')
ORACLE = 'oracle'
#: part of every score key: raise it when what a score record holds changes, so old records are redone
SCORE_VERSION = 1


@dataclass(frozen=True)
class Predictor:
    """What is scored.

    Attributes:
        name: the curve's name and its scores folder.
        checkpoint: the checkpoint file (None for the oracle).
        sha256: the checkpoint file's sha256 (`ORACLE` for the oracle).
    """

    name: str
    checkpoint: Path | None
    sha256: str

    @property
    def is_oracle(self) -> bool:
        return self.checkpoint is None


def predictors(ckpts: list[str], oracle: bool) -> list[Predictor]:
    """`[NAME=]PATH` checkpoints (name default: the run folder, `RUN` of `RUN/last.pt` or of
    `RUN/train/last.pt`) and, with `oracle`, the oracle.

    Raises:
        SweepError: a missing checkpoint, a bad or repeated name, or nothing to score.
    """
    out = [Predictor(ORACLE, None, ORACLE)] if oracle else []
    for text in ckpts:
        name, sep, path = text.partition('=')
        if not sep:
            path = text
            parent = Path(path).resolve().parent
            name = parent.parent.name if parent.name == 'train' else parent.name
        path = Path(path)
        if not path.is_file():
            raise SweepError(f'--ckpt: no checkpoint at {path}')
        if not name or '/' in name or name in ('.', '..', ORACLE):
            raise SweepError(f'--ckpt {text}: expected NAME=PATH with a folder name other than "oracle", got {name!r}')
        out.append(Predictor(name, path, sha256_file(path)))
    names = [p.name for p in out]
    dup = next((n for n in names if names.count(n) > 1), None)
    if dup:
        raise SweepError(f'--ckpt: two predictors are named {dup!r}: name them with NAME=PATH')
    if not out:
        raise SweepError('nothing to score: give --ckpt [NAME=]PATH (repeatable) and/or --oracle')
    return out


def evaluation(sweep: Sweep, index: int) -> dict:
    """How value `index` is scored: the cameras dropped, the prior's target mIoU (None: the
    checkpoint's own prior) and the oracle's shift in metres."""
    value = sweep.factor.values[index].get(sweep.factor.evaluation) if sweep.factor.evaluation else None
    key = sweep.factor.evaluation
    drop = []
    if key == 'eval.drop_cameras':
        drop = list(DROP_ORDER[:value]) if isinstance(value, int) else list(value)
    return {'drop_cameras': drop, 'prior_miou': value if key == 'eval.prior_miou' else None,
            'oracle_noise': float(value) if key == 'eval.oracle_noise' else 0.0}


def score_key(predictor: Predictor, set_dir: Path, ev: dict) -> str:
    """sha256 (16 hex digits) of what a score depends on: the predictor, the set and the evaluation."""
    manifest = set_dir / 'manifest.json'
    parts = [SCORE_VERSION, predictor.sha256, sha256_file(manifest) if manifest.exists() else '', ev]
    return hashlib.sha256(json.dumps(parts, sort_keys=True).encode()).hexdigest()[:16]


def _with_prior(predictor: Predictor, miou: float, folder: Path) -> Path:
    """The checkpoint with its prior replaced by the `noisy` prior at target mIoU `miou` (a copy)."""
    import io

    import torch

    from hgeo.train.checkpoint import load_checkpoint
    from simdata.files import atomic_write

    state = load_checkpoint(predictor.checkpoint)
    config = dict(state['config'], **{'data.prior.source': 'noisy', 'data.prior.target_miou': float(miou)})
    path = folder / f'prior-{miou:g}.pt'
    buf = io.BytesIO()
    torch.save({'model': state['model'], 'config': config, 'step': state['step'],
                'git_revision': state.get('git_revision')}, buf)
    atomic_write(path, buf.getvalue())
    return path


#: the metrics a segment without ground-truth traffic elements does not have (nothing to find or link)
TE_METRICS = ('DET_t', 'TOP_lt', 'OLS')


def _by_segment(gt: dict, sub: dict) -> dict:
    """`{segment id: metrics}`: the submission scored on each segment's frames alone. A segment
    without traffic elements in its GT (a straight road) has NaN for `TE_METRICS`: the metric would
    give it 1 or 0 for nothing to find, which is no measurement."""
    from hgeo.metrics import evaluate_centerline

    out = {}
    for seg in sorted({t[1] for t in gt}):
        g = {t: f for t, f in gt.items() if t[1] == seg}
        s = {**sub, 'results': {t: r for t, r in sub['results'].items() if t in g}}
        m = {k: float(v) for k, v in evaluate_centerline(g, s, split=SPLIT).items()}
        if not any(f['annotation']['traffic_element'] for f in g.values()):
            m |= dict.fromkeys(TE_METRICS, math.nan)
        out[seg] = m
    return out


def score(sweep: Sweep, data: Path, predictor: Predictor, index: int, scores: Path,
          progress: bool = False) -> tuple[dict, bool]:
    """(the score record of value `index`, whether it was reused)."""
    from hgeo.metrics import evaluate_centerline
    from hgeo.metrics.oracle import oracle_submission
    from hgeo.train.evaluate import evaluate, gt_collection

    set_dir = data / sweep.set_names[index]
    ev = evaluation(sweep, index)
    key = score_key(predictor, set_dir, ev)
    folder = scores / predictor.name
    out = folder / f'v{index}.json'
    if out.exists():
        try:
            old = json.loads(out.read_text())
        except (OSError, ValueError):
            old = {}
        if old.get('key') == key:
            return old, True
    folder.mkdir(parents=True, exist_ok=True)
    gt = gt_collection(set_dir, SPLIT)
    if predictor.is_oracle:
        sub = oracle_submission(gt, 'centerline', shift=ev['oracle_noise'])
        pooled = {k: float(v) for k, v in evaluate_centerline(gt, sub, split=SPLIT).items()}
    else:
        ckpt = predictor.checkpoint
        if ev['prior_miou'] is not None:
            ckpt = _with_prior(predictor, ev['prior_miou'], folder)
        m = evaluate(ckpt, set_dir, split=SPLIT, drop_cams=tuple(ev['drop_cameras']),
                     out=folder / f'v{index}-eval.json', progress=progress)
        pooled = {k: m[k] for k in METRICS}
        sub = pickle.loads((folder / f'v{index}-eval.pkl').read_bytes())
    record = {'key': key, 'predictor': predictor.name, 'checkpoint': str(predictor.checkpoint or ''),
              'value': sweep.factor.values[index], 'axis': sweep.factor.axis[index], 'set': sweep.set_names[index],
              'evaluation': ev, 'frames': len(gt), 'pooled': pooled, 'segments': _by_segment(gt, sub)}
    atomic_write_json(out, record, indent=2, allow_nan=True)
    return record, False


def summary(records: list[dict]) -> dict:
    """Per metric, the mean over segments and its 95 % t-interval (non-finite segment values left out)."""
    out = {}
    for metric in METRICS:
        values = [s[metric] for r in records for s in r['segments'].values() if math.isfinite(s[metric])]
        out[metric] = t_interval(values).to_dict()
    return out


def report(sweep: Sweep, curves: dict) -> dict:
    """The sweep's JSON: per predictor, one point per value (pooled metrics and intervals over segments)."""
    from hgeo.train.checkpoint import git_revision

    preds = {}
    for name, records in curves.items():
        preds[name] = {'checkpoint': records[0]['checkpoint'] if records else '',
                       'points': [{k: r[k] for k in ('value', 'axis', 'set', 'evaluation', 'frames', 'pooled')}
                                  | {'segments': len(r['segments']), **summary([r])} for r in records]}
    return {'sweep': sweep.name, 'sweep_file': sweep.path.name, 'sweep_hash': sweep.hash,
            'git_revision': git_revision(), 'confidence': 0.95,
            'factor': {'keys': list(sweep.factor.keys), 'values': list(sweep.factor.values),
                       'axis': list(sweep.factor.axis), 'label': sweep.factor.label},
            'predictors': preds}


def run_sweep(sweep: Sweep, data, out, preds: list[Predictor], *, echo=print, progress: bool = False) -> dict:
    """Score every predictor on every value (finished scores reused); write `OUT/<sweep>.json` and `.png`.

    Returns:
        the report, with `counts` (`scored`, `reused`).
    """
    from hgeo.sweep.plot import figure

    data, out = Path(data), Path(out)
    if sweep.factor.evaluation == 'eval.oracle_noise' and any(not p.is_oracle for p in preds):
        raise SweepError(f'{sweep.path}: sweep.factor.key: eval.oracle_noise moves the oracle\'s lanes; it scores '
                         'only --oracle, not a checkpoint')
    check_prepared(sweep, data)
    if any(not p.is_oracle for p in preds):
        for name in sorted(set(sweep.set_names)):
            if not any((data / name / SPLIT).glob('*/image')):
                raise SweepError(f'--ckpt: {data / name} has no rendered images (its scene sets render.enabled = '
                                 'false): a checkpoint needs the cameras; score it with --oracle alone')
    curves: dict = {}
    counts = {'scored': 0, 'reused': 0}
    from tqdm import tqdm

    jobs = [(p, i) for p in preds for i in range(len(sweep.factor.values))]
    for p, i in tqdm(jobs, desc=f'sweep {sweep.name}', disable=not progress):
        record, reused = score(sweep, data, p, i, out / 'scores', progress=False)
        counts['reused' if reused else 'scored'] += 1
        curves.setdefault(p.name, []).append(record)
        s = summary([record])
        echo(f'{p.name} v{i} {json.dumps(sweep.factor.values[i])}: '
             + ', '.join(f'{m} {s[m]["mean"]:.3f}' for m in ('DET_l', 'TOP_ll', 'DET_t', 'OLS'))
             + (' (reused)' if reused else ''))
    rep = report(sweep, curves)
    atomic_write_json(out / f'{sweep.name}.json', rep, indent=2, allow_nan=True)
    figure(rep, out / f'{sweep.name}.png')
    return rep | {'counts': counts}

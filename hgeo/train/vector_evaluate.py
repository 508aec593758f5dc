"""Run a vector-map checkpoint over a split, write the ``vectors`` submission and score it
(`hgeo.metrics.evaluate_vectormap`: AP_ped, AP_div, AP_boun, mAP).

The frames run one at a time in the split's order (segment, then timestamp), so that a streaming
model (`model.vectormap.streaming`) carries its memory from each frame to the next of its segment.
"""

from __future__ import annotations

import pickle
from pathlib import Path

import torch

from hgeo.train.evaluate import EvaluationError, drop_cameras, parse_cams
from hgeo.train.segment_evaluate import segment_gt
from hgeo.train.submission import submission
from hgeo.train.vector_submission import to_vector_submission
from simdata.files import atomic_write, atomic_write_json


@torch.no_grad()
def predict_vectors(model, loader, device, drop_cams=(), score_threshold: float = 0.0, progress: bool = True,
                    cameras=()) -> dict:
    """Per-frame `vectors` results `{token: {'predictions': ...}}` of `model` over `loader` (in order; the
    streaming memory of each call goes into the next)."""
    from tqdm import tqdm
    results, memory = {}, None
    for batch in tqdm(loader, desc='eval', disable=not progress, leave=False):
        batch = drop_cameras(batch, drop_cams, cameras).to(device)
        outputs = model(batch, memory)
        memory = outputs.get('memory')
        results.update(to_vector_submission(outputs, batch, score_threshold))
    return results


def evaluate_vectors(ckpt, data_root, *, split: str = 'val', drop_cams=(), out=None, score_threshold: float = 0.0,
                     progress: bool = True, device: str | None = None, model_factory=None, subset: str = '') -> dict:
    """Score vector-map checkpoint `ckpt` on `data_root`'s `split`.

    Writes `<out stem>.pkl` (the submission) next to `out` (metrics JSON) when `out` is given.

    Returns:
        {'AP_ped', 'AP_div', 'AP_boun', 'mAP', 'frames', 'step', 'split', 'drop_cams', 'checkpoint',
        'git_revision'}.

    Raises:
        EvaluationError: no checkpoint, not a vector-map model, an unreadable split or GT, or a
            malformed submission; one line.
    """
    from hgeo.metrics import SubmissionError, evaluate_vectormap
    from hgeo.train.checkpoint import load_model
    from hgeo.train.factory import build_dataset, collate_fn

    if not Path(ckpt).exists():
        raise EvaluationError(f'no checkpoint at {ckpt}')
    device = device or ('cuda' if torch.cuda.is_available() else 'cpu')
    model, cfg, state = load_model(ckpt, device, model_factory)
    if cfg.model.task != 'vectormap':
        raise EvaluationError(f'{ckpt}: model.task is {cfg.model.task!r}; the vector-map benchmark needs a '
                              "model trained with model.task = 'vectormap'")
    gt = segment_gt(data_root, split, subset or cfg.data.subset)
    try:
        ds = build_dataset(cfg, data_root, split, subset=subset or None, clip=1)
    except (FileNotFoundError, ValueError, KeyError) as e:
        raise EvaluationError(f'cannot read split {split!r} of {data_root}: {e}') from None
    if len(ds.cameras) != cfg.model.views:
        raise EvaluationError(f'{ckpt}: the model takes {cfg.model.views} cameras (model.num_cams), the frames '
                              f'of {data_root} have {len(ds.cameras)} ({", ".join(ds.cameras)})')
    drop_cams = parse_cams(drop_cams, ds.cameras) if isinstance(drop_cams, str) else tuple(drop_cams)
    loader = torch.utils.data.DataLoader(ds, batch_size=1, shuffle=False, collate_fn=collate_fn(cfg))
    results = predict_vectors(model, loader, device, drop_cams, score_threshold, progress, ds.cameras)
    results = {t: r for t, r in results.items() if t in gt}
    sub = submission(results)
    try:
        metrics = evaluate_vectormap({t: gt[t] for t in results}, sub, split=split)
    except SubmissionError as e:
        raise EvaluationError(f'malformed submission: {e}') from None
    metrics = {k: float(v) for k, v in metrics.items()}
    metrics.update(frames=len(results), step=int(state['step']), split=split, drop_cams=list(drop_cams),
                   checkpoint=str(ckpt), git_revision=state.get('git_revision'))
    if out:
        out = Path(out)
        atomic_write(out.with_suffix('.pkl'), pickle.dumps(sub))
        atomic_write_json(out, metrics, indent=2, allow_nan=True)
    return metrics

"""Run a lane-segment checkpoint over a split, write the official lane-segment submission and score it
(`hgeo.metrics.evaluate_lanesegment`: AP_ls, AP_ped, mAP, TOP_lsls and the rest).

`open_task_split` and `score_and_write` are the parts every benchmark read from the lane-segment GT
shares (the vector-map one too, `hgeo.train.vector_evaluate`)."""

from __future__ import annotations

import glob
import os
from pathlib import Path

import torch

from hgeo.train.evaluate import EvaluationError, drop_cameras, parse_cams, write_scores
from hgeo.train.segment_submission import to_segment_submission
from hgeo.train.submission import submission

#: the benchmarks' names in messages, by model.task
BENCHMARK_NAMES = {'lanesegment': 'lane-segment', 'vectormap': 'vector-map'}


def segment_gt(data_root, split: str, subset: str = '') -> dict:
    """`{token: frame}` lane-segment GT of `split`: the collection `data_dict_{subset}_{split}_lanesegnet.pkl`
    (any subset's when `subset` is empty), else the `-ls.json` files of the dataset folder."""
    from hgeo.metrics import GroundTruthError, load_ground_truth
    paths = sorted(glob.glob(os.path.join(data_root, f'data_dict_{subset or "*"}_{split}_lanesegnet.pkl')))
    try:
        return load_ground_truth(paths[0] if paths else str(data_root), 'lanesegment', split=split)
    except GroundTruthError as e:
        raise EvaluationError(str(e)) from None


@torch.no_grad()
def predict_segments(model, loader, device, drop_cams=(), score_threshold: float = 0.0, progress: bool = True,
                     cameras=()) -> dict:
    """Per-frame lane-segment submission results `{token: {'predictions': ...}}` of `model` over `loader`."""
    from tqdm import tqdm
    results = {}
    for batch in tqdm(loader, desc='eval', disable=not progress, leave=False):
        batch = drop_cameras(batch, drop_cams, cameras).to(device)
        results.update(to_segment_submission(model(batch), batch, score_threshold))
    return results


def open_task_split(ckpt, data_root, split: str, task: str, *, device: str | None = None, model_factory=None,
                    subset: str = '', **dataset_kwargs):
    """What scoring a checkpoint of `model.task = task` on `data_root`'s `split` needs, read from the
    lane-segment GT (`segment_gt`) and the task's dataset (`hgeo.train.factory.build_dataset`, with
    `dataset_kwargs`).

    Returns:
        (model in eval mode on `device`, Config, checkpoint dict, GT `{token: frame}`, dataset, device).

    Raises:
        EvaluationError: no checkpoint, a model of another task, an unreadable split or GT, or frames with
            another camera count; one line.
    """
    from hgeo.train.checkpoint import load_model
    from hgeo.train.factory import build_dataset

    if not Path(ckpt).exists():
        raise EvaluationError(f'no checkpoint at {ckpt}')
    device = device or ('cuda' if torch.cuda.is_available() else 'cpu')
    model, cfg, state = load_model(ckpt, device, model_factory)
    if cfg.model.task != task:
        raise EvaluationError(f'{ckpt}: model.task is {cfg.model.task!r}; the {BENCHMARK_NAMES.get(task, task)} '
                              f"benchmark needs a model trained with model.task = {task!r}")
    gt = segment_gt(data_root, split, subset or cfg.data.subset)
    try:
        ds = build_dataset(cfg, data_root, split, subset=subset or None, **dataset_kwargs)
    except (FileNotFoundError, ValueError, KeyError) as e:
        raise EvaluationError(f'cannot read split {split!r} of {data_root}: {e}') from None
    if len(ds.cameras) != cfg.model.views:
        raise EvaluationError(f'{ckpt}: the model takes {cfg.model.views} cameras (model.num_cams), the frames '
                              f'of {data_root} have {len(ds.cameras)} ({", ".join(ds.cameras)})')
    return model, cfg, state, gt, ds, device


def score_and_write(results: dict, gt: dict, score, *, state: dict, split: str, drop_cams, ckpt, out=None) -> dict:
    """Score the per-frame `results` (those with GT) with `score(gt, submission, split=split)`, add the run's
    facts (frames, step, split, drop_cams, checkpoint, git_revision) and write `<out stem>.pkl` (the
    submission) and `out` (the metrics JSON) when `out` is given.

    Raises:
        EvaluationError: a malformed submission.
    """
    from hgeo.metrics import SubmissionError

    results = {t: r for t, r in results.items() if t in gt}
    sub = submission(results)
    try:
        metrics = score({t: gt[t] for t in results}, sub, split=split)
    except SubmissionError as e:
        raise EvaluationError(f'malformed submission: {e}') from None
    metrics = {k: float(v) for k, v in metrics.items()} | {'frames': len(results)}
    return write_scores(metrics, sub, out, ckpt, state, split, drop_cams)


def evaluate_segments(ckpt, data_root, *, split: str = 'val', drop_cams=(), out=None, batch_size: int = 1,
                      score_threshold: float = 0.0, progress: bool = True, device: str | None = None,
                      model_factory=None, subset: str = '') -> dict:
    """Score lane-segment checkpoint `ckpt` on `data_root`'s `split`.

    Writes `<out stem>.pkl` (the submission) next to `out` (metrics JSON) when `out` is given.

    Returns:
        {'AP_ls', 'AP_ped', 'mAP', 'TOP_lsls', 'DET_a', 'DET_t', 'TOP_lste', 'UniScore', 'frames', 'step',
        'split', 'drop_cams', 'checkpoint', 'git_revision'}.

    Raises:
        EvaluationError: no checkpoint, not a lane-segment model, an unreadable split or GT, or a
            malformed submission; one line.
    """
    from hgeo.metrics import evaluate_lanesegment
    from hgeo.train.factory import collate_fn

    model, cfg, state, gt, ds, device = open_task_split(ckpt, data_root, split, 'lanesegment', device=device,
                                                        model_factory=model_factory, subset=subset)
    drop_cams = parse_cams(drop_cams, ds.cameras) if isinstance(drop_cams, str) else tuple(drop_cams)
    loader = torch.utils.data.DataLoader(ds, batch_size=batch_size, shuffle=False, collate_fn=collate_fn(cfg.model))
    results = predict_segments(model, loader, device, drop_cams, score_threshold, progress, ds.cameras)
    return score_and_write(results, gt, evaluate_lanesegment, state=state, split=split, drop_cams=drop_cams,
                           ckpt=ckpt, out=out)

"""Run a checkpoint over a split, write the official submission and score it (OpenLane-V2 centerline)."""

from __future__ import annotations

import glob
import os
import pickle
from pathlib import Path

import numpy as np
import torch

from hgeo.data.batch import CAMERAS
from hgeo.train.submission import submission, to_submission
from simdata.files import atomic_write, atomic_write_json


class EvaluationError(RuntimeError):
    """One-line failure of `hgeo eval`."""


def parse_cams(text: str | None, cameras=CAMERAS) -> tuple[str, ...]:
    """`--drop-cams` names, each one of `cameras` (the dataset's, `OpenLaneDataset.cameras`)."""
    if not text:
        return ()
    cams = tuple(c.strip() for c in text.split(',') if c.strip())
    bad = [c for c in cams if c not in cameras]
    if bad:
        raise EvaluationError(f'--drop-cams: unknown camera {bad[0]!r} (cameras: {", ".join(cameras)})')
    return cams


def drop_cameras(batch, cams, cameras=CAMERAS):
    """A copy of `batch` without the `cams` views: their images are zeroed and the prior is re-fused
    from the other cameras' shares (`hgeo.data.batch.drop_views`), so nothing of them reaches the model.
    `cameras` names the batch's views, in order."""
    if not cams:
        return batch
    from hgeo.data.batch import drop_views
    drop = torch.zeros(batch.images.shape[:2], dtype=torch.bool)
    for c in cams:
        drop[:, list(cameras).index(c)] = True
    return drop_views(batch, drop)


def gt_collection(data_root, split: str, point_interval: int = 20, subset: str = '') -> dict:
    """`{token: frame}` GT of `split` from `DATA/data_dict_{subset}_{split}.pkl` (or `data_dict_{subset}.json`;
    the one subset there when `subset` is empty, several refused), centerlines taken `[::point_interval]` when the collection keeps every point
    (train: 201 -> 11 points, as val/test)."""
    from hgeo.metrics import GroundTruthError, load_ground_truth
    from hgeo.metrics.io import data_dict_of
    paths = [p for p in sorted(glob.glob(os.path.join(data_root, f'data_dict_{subset or "*"}_{split}.pkl')))
             if not p.endswith('_lanesegnet.pkl')]
    if len(paths) > 1:
        raise EvaluationError(f'{data_root} holds the {split} collections of several subsets '
                              f'({", ".join(os.path.basename(p) for p in paths)}): pick one with data.subset')
    try:
        if not paths:
            if glob.glob(os.path.join(data_root, 'data_dict_*.json')):
                return load_ground_truth(data_dict_of(data_root, subset), 'centerline', point_interval, split)
            raise EvaluationError(f'no GT collection data_dict_*_{split}.pkl in {data_root}')
        gt = load_ground_truth(paths[0], 'centerline', point_interval, split)
    except GroundTruthError as e:
        raise EvaluationError(str(e)) from None
    for frame in gt.values():
        for lane in frame['annotation']['lane_centerline']:
            pts = np.asarray(lane['points'])
            if len(pts) > 11:
                lane['points'] = pts[::point_interval]
    return gt


@torch.no_grad()
def predict(model, loader, device, drop_cams=(), score_threshold: float = 0.0, progress: bool = True,
            cameras=CAMERAS, on_outputs=None) -> dict:
    """Per-frame submission results `{token: {'predictions': ...}}` of `model` over `loader`;
    `on_outputs(outputs, batch)`, when given, sees every batch's raw model outputs."""
    results = {}
    from tqdm import tqdm
    for batch in tqdm(loader, desc='eval', disable=not progress, leave=False):
        batch = drop_cameras(batch, drop_cams, cameras).to(device)
        outputs = model(batch)
        if on_outputs is not None:
            on_outputs(outputs, batch)
        results.update(to_submission(outputs, batch, score_threshold))
    return results


def open_frames(cfg, data_root, split: str, *, point_interval: int = 20, subset: str = '', source='') -> tuple:
    """The GT and the frames of `data_root`'s `split` that a model of `cfg` is scored on.

    Args:
        cfg: the run's `hgeo.train.config.Config` (its `data` reads the frames; `model.views` is checked).
        subset: the `data_dict_{subset}` index to read (default: `cfg.data.subset`, else any).
        source: what the model came from, for the camera-count message.

    Returns:
        (GT `{token: frame}` (`gt_collection`), the `OpenLaneDataset`).

    Raises:
        EvaluationError: an unreadable split, or frames with another camera count.
    """
    from hgeo.data import OpenLaneDataset

    gt = gt_collection(data_root, split, point_interval, subset or cfg.data.subset)
    try:
        ds = OpenLaneDataset(data_root, split, cfg.data, subset=subset or None)
    except (FileNotFoundError, ValueError, KeyError) as e:
        raise EvaluationError(f'cannot read split {split!r} of {data_root}: {e}') from None
    if len(ds.cameras) != cfg.model.views:  # a run's config lists its cameras; older ones give only the count
        raise EvaluationError(f'{source}: the model takes {cfg.model.views} cameras (model.num_cams), the frames '
                              f'of {data_root} have {len(ds.cameras)} ({", ".join(ds.cameras)})')
    return gt, ds


def frame_loader(ds, batch_size: int = 1):
    """The DataLoader of `ds` in file order."""
    from hgeo.data import collate
    return torch.utils.data.DataLoader(ds, batch_size=batch_size, shuffle=False, collate_fn=collate)


def open_split(ckpt, data_root, split: str = 'val', *, batch_size: int = 1, point_interval: int = 20,
               device: str | None = None, model_factory=None, subset: str = ''):
    """What scoring checkpoint `ckpt` on `data_root`'s `split` needs.

    Returns:
        (model in eval mode on `device`, Config, checkpoint dict, GT `{token: frame}` (`gt_collection`),
        the `OpenLaneDataset`, its DataLoader in file order, the device).

    Raises:
        EvaluationError: no checkpoint, an unreadable split, or frames with another camera count.
    """
    from hgeo.train.checkpoint import load_model

    if not Path(ckpt).exists():
        raise EvaluationError(f'no checkpoint at {ckpt}')
    device = device or ('cuda' if torch.cuda.is_available() else 'cpu')
    model, cfg, state = load_model(ckpt, device, model_factory)
    gt, ds = open_frames(cfg, data_root, split, point_interval=point_interval, subset=subset, source=ckpt)
    return model, cfg, state, gt, ds, frame_loader(ds, batch_size), device


def score(model, gt: dict, loader, device, split: str, *, drop_cams=(), score_threshold: float = 0.0,
          progress: bool = True, cameras=CAMERAS) -> tuple[dict, dict]:
    """OpenLane-V2 centerline metrics of `model` (in eval mode) over `loader`'s frames that `gt` holds.

    Returns:
        ({'DET_l', 'DET_t', 'TOP_ll', 'TOP_lt', 'OLS', 'frames'}, the submission).

    Raises:
        EvaluationError: the submission is malformed.
    """
    from hgeo.metrics import SubmissionError, evaluate_centerline

    results = predict(model, loader, device, drop_cams, score_threshold, progress, cameras)
    results = {t: r for t, r in results.items() if t in gt}
    sub = submission(results)
    try:
        metrics = evaluate_centerline(gt, sub, split=split)
    except SubmissionError as e:
        raise EvaluationError(f'malformed submission: {e}') from None
    metrics = {k: float(v) for k, v in metrics.items()}
    metrics['frames'] = len(results)
    return metrics, sub


def evaluate(ckpt, data_root, *, split: str = 'val', drop_cams=(), out=None, batch_size: int = 1,
             score_threshold: float = 0.0, point_interval: int = 20, progress: bool = True,
             device: str | None = None, model_factory=None, subset: str = '', frames=None, dataset=None) -> dict:
    """Score checkpoint `ckpt` on `data_root`'s `split`.

    Writes `<out stem>.pkl` (the submission) next to `out` (metrics JSON) when `out` is given.

    Args:
        frames: indices of the split's frames (file order) to score instead of all of them, against
            their GT (None: every frame).
        dataset: the split's frames, in file order, to read them from instead of a fresh
            `OpenLaneDataset` (e.g. `hgeo.train.memory_cache.MemoryCache` of it, kept between calls).

    Returns:
        {'DET_l', 'DET_t', 'TOP_ll', 'TOP_lt', 'OLS', 'frames', 'step', 'split', 'drop_cams'}.
    """
    model, _cfg, state, gt, ds, loader, device = open_split(
        ckpt, data_root, split, batch_size=batch_size, point_interval=point_interval, device=device,
        model_factory=model_factory, subset=subset)
    drop_cams = parse_cams(drop_cams, ds.cameras) if isinstance(drop_cams, str) else tuple(drop_cams)
    parse_cams(','.join(drop_cams), ds.cameras)
    if dataset is not None or frames is not None:
        source = ds if dataset is None else dataset
        if frames is not None:  # some of the split's frames, against their GT
            source = torch.utils.data.Subset(source, list(frames))
            keep = {tuple(ds.tokens[i]) for i in frames}
            gt = {t: v for t, v in gt.items() if tuple(t) in keep}
        loader = frame_loader(source, batch_size)
    metrics, sub = score(model, gt, loader, device, split, drop_cams=drop_cams, score_threshold=score_threshold,
                         progress=progress, cameras=ds.cameras)
    return write_scores(metrics, sub, out, ckpt, state, split, drop_cams)


def write_scores(metrics: dict, sub: dict, out, ckpt, state: dict, split: str, drop_cams) -> dict:
    """``metrics`` with the checkpoint's provenance (step, split, dropped cameras, path, git revision);
    with ``out``, the submission beside it as ``out.pkl`` and the metrics as ``out`` (JSON), atomically."""
    metrics.update(step=int(state['step']), split=split, drop_cams=list(drop_cams),
                   checkpoint=str(ckpt), git_revision=state.get('git_revision'))
    if out:
        out = Path(out)
        atomic_write(out.with_suffix('.pkl'), pickle.dumps(sub))
        atomic_write_json(out, metrics, indent=2, allow_nan=True)
    return metrics

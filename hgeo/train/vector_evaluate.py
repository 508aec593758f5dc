"""Run a vector-map checkpoint over a split, write the ``vectors`` submission and score it
(`hgeo.metrics.evaluate_vectormap`: AP_ped, AP_div, AP_boun, mAP).

The frames run one at a time in the split's order (segment, then timestamp), so that a streaming
model (`model.vectormap.streaming`) carries its memory from each frame to the next of its segment.
"""

from __future__ import annotations

import torch

from hgeo.train.evaluate import drop_cameras, parse_cams
from hgeo.train.segment_evaluate import open_task_split, score_and_write
from hgeo.train.vector_submission import to_vector_submission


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
    from hgeo.metrics import evaluate_vectormap
    from hgeo.train.factory import collate_fn

    model, cfg, state, gt, ds, device = open_task_split(ckpt, data_root, split, 'vectormap', device=device,
                                                        model_factory=model_factory, subset=subset, clip=1)
    drop_cams = parse_cams(drop_cams, ds.cameras) if isinstance(drop_cams, str) else tuple(drop_cams)
    loader = torch.utils.data.DataLoader(ds, batch_size=1, shuffle=False, collate_fn=collate_fn(cfg.model))
    results = predict_vectors(model, loader, device, drop_cams, score_threshold, progress, ds.cameras)
    return score_and_write(results, gt, evaluate_vectormap, state=state, split=split, drop_cams=drop_cams,
                           ckpt=ckpt, out=out)

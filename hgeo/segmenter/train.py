"""Train the perspective segmenter on a dataset's rendered ``semantic/`` labels.

Every camera image of the ``train`` split is one sample. Each step draws ``batch_size`` of them
and a random crop of each (``hgeo.segmenter.sampling.Batches``: seeded epochs, optionally slots
given to images of a rare class), augments them (``Photometric``) and takes an AdamW step on the
class-weighted cross-entropy (``class_weights``: thin classes weigh more), plus, when their weights
are set, the soft Dice and Lovász-softmax losses (``hgeo.segmenter.losses``). ``losses`` returns
the named unweighted terms, ``total`` weighs them. The learning rate warms up linearly and decays
on a cosine. ``OUT/last.pt`` is the checkpoint, ``OUT/log.jsonl`` one line
per logged step, ``OUT/train.json`` the summary (frames, weights, wall time).
"""

from __future__ import annotations

import json
import math
import time
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F

from hgeo.segmenter.augment import Photometric
from hgeo.segmenter.checkpoint import save
from hgeo.segmenter.config import SEG_CLASSES, SegmenterConfig
from hgeo.segmenter.data import class_frequencies, load_split
from hgeo.segmenter.model import UNet
from hgeo.segmenter.sampling import Batches

LOG_EVERY = 25


def class_weights(freq: np.ndarray, cfg: SegmenterConfig) -> np.ndarray:
    """(K,) cross-entropy weights: ``train.class_weights`` when given, else ``1 / sqrt(f)`` of the
    pixel frequencies ``freq`` normalised to a mean of 1 and capped at ``train.max_class_weight``
    (a class absent from the data gets the cap)."""
    if cfg.train.class_weights:
        return np.asarray(cfg.train.class_weights, np.float64)
    w = 1.0 / np.sqrt(np.maximum(freq, 1e-12))
    w = w / w[freq > 0].mean() if (freq > 0).any() else np.ones_like(w)
    return np.minimum(w, cfg.train.max_class_weight)


def _lr(step: int, cfg: SegmenterConfig) -> float:
    t = cfg.train
    if step < t.warmup_steps:
        return t.lr * (step + 1) / t.warmup_steps
    p = (step - t.warmup_steps) / max(t.steps - t.warmup_steps, 1)
    return t.lr * (t.min_lr_ratio + (1 - t.min_lr_ratio) * 0.5 * (1 + math.cos(math.pi * min(p, 1.0))))


def losses(logits: torch.Tensor, labels: torch.Tensor, weight: torch.Tensor, cfg: SegmenterConfig) -> dict:
    """Named unweighted loss terms: ``ce`` (class-weighted cross-entropy) always, ``dice`` and
    ``lovasz`` when their ``train`` weight is above 0.

    Shape:
        - logits: :math:`(B, K, h, w)`; labels: :math:`(B, h, w)` int64; weight: :math:`(K,)`.
    """
    from hgeo.segmenter.losses import lovasz_softmax_loss, soft_dice_loss

    out = {"ce": F.cross_entropy(logits, labels, weight=weight)}
    if cfg.train.dice_weight > 0:
        out["dice"] = soft_dice_loss(logits, labels)
    if cfg.train.lovasz_weight > 0:
        out["lovasz"] = lovasz_softmax_loss(logits, labels)
    return out


def total(terms: dict, cfg: SegmenterConfig) -> torch.Tensor:
    """The training loss: ``ce + dice_weight * dice + lovasz_weight * lovasz`` (the one place terms are weighed)."""
    loss = terms["ce"]
    for name, w in (("dice", cfg.train.dice_weight), ("lovasz", cfg.train.lovasz_weight)):
        if name in terms:
            loss = loss + w * terms[name]
    return loss


def to_tensor(images: np.ndarray) -> torch.Tensor:
    """(B, h, w, 3) uint8 -> (B, 3, h, w) float in [0, 1]."""
    return torch.from_numpy(np.ascontiguousarray(images)).permute(0, 3, 1, 2).float() / 255.0


def train(cfg: SegmenterConfig, data: Path, out: Path, log=print) -> dict:
    """Train on ``data``'s train split; write ``out/last.pt``, ``log.jsonl``, ``train.json``.

    Returns:
        the summary written to ``train.json`` (``steps``, ``seconds`` of wall clock, ``cpu_seconds``
        of this process, which the machine's other load does not inflate, ``frames``, ``images``,
        ``class_weights``, ``final_loss``).
    """
    from hgeo.dataformat import atomic_write

    t0, cpu0 = time.perf_counter(), time.process_time()
    if cfg.train.threads:
        torch.set_num_threads(cfg.train.threads)
    torch.manual_seed(cfg.train.seed)
    gen = torch.Generator().manual_seed(cfg.train.seed)
    ds = load_split(Path(data), "train", cfg.model.image_size)
    weights = class_weights(class_frequencies(ds.labels), cfg)
    log(f"hgeo segmenter: {len(ds.names)} images; class weights "
        + ", ".join(f"{c}={w:.2f}" for c, w in zip(SEG_CLASSES, weights)))
    model = UNet(cfg.model).train()
    aug = Photometric(cfg.augment)
    opt = torch.optim.AdamW(model.parameters(), lr=cfg.train.lr, weight_decay=cfg.train.weight_decay)
    w = torch.tensor(weights, dtype=torch.float32)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    lines, batches, loss = [], Batches(ds.images, ds.labels, cfg.train, gen), torch.tensor(0.0)
    for step in range(cfg.train.steps):
        im, lab = next(batches)
        x, y = aug(to_tensor(im), torch.from_numpy(lab).long())
        for g in opt.param_groups:
            g["lr"] = _lr(step, cfg)
        terms = losses(model(x), y, w, cfg)
        loss = total(terms, cfg)
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
        if step % LOG_EVERY == 0 or step == cfg.train.steps - 1:
            value = float(loss.detach())
            parts = {k: round(float(v.detach()), 5) for k, v in terms.items()} if len(terms) > 1 else {}
            lines.append(json.dumps({"step": step + 1, "loss": round(value, 5), **parts, "lr": _lr(step, cfg)}))
            log(f"  step {step + 1:5d}/{cfg.train.steps}  loss {value:.4f}"
                + "".join(f"  {k} {v:.4f}" for k, v in parts.items()))
    save(out / "last.pt", model, cfg, cfg.train.steps, weights.tolist())
    atomic_write(out / "log.jsonl", ("\n".join(lines) + "\n").encode())
    n_frames = len({n.rsplit("/", 1)[0] for n in ds.names})
    summary = {"steps": cfg.train.steps, "seconds": round(time.perf_counter() - t0, 2),
               "cpu_seconds": round(time.process_time() - cpu0, 2), "frames": n_frames,
               "images": len(ds.names), "image_size": list(cfg.model.image_size),
               "class_weights": dict(zip(SEG_CLASSES, [round(float(v), 4) for v in weights])),
               "final_loss": round(float(loss.detach()), 5), "threads": torch.get_num_threads()}
    atomic_write(out / "train.json", (json.dumps(summary, indent=1) + "\n").encode())
    return summary


__all__ = ["class_weights", "losses", "to_tensor", "total", "train"]

"""Overlap losses of the segmenter beside its cross-entropy: soft Dice and Lovász-softmax.

Both are computed per class over every pixel of the batch and averaged over the classes present in
the batch's labels, so a thin class (a stop line of a few hundred pixels in a batch) weighs as much
as the road. Each returns one unweighted scalar; ``hgeo.segmenter.train`` weighs them
(``train.dice_weight``, ``train.lovasz_weight``).

Soft Dice of class k: ``1 - (2 sum p_k y_k + eps) / (sum p_k + sum y_k + eps)`` with ``p`` the
softmax probabilities and ``y`` the one-hot labels. Lovász-softmax (Berman, Triki and Blaschko,
CVPR 2018): for every class, the pixel errors ``|y_k - p_k|`` sorted in decreasing order, dotted
with the gradient of the Lovász extension of the Jaccard loss at that order; a convex surrogate of
``1 - IoU``.
"""

from __future__ import annotations

import torch


def _check(logits: torch.Tensor, labels: torch.Tensor) -> None:
    if logits.dim() != 4 or labels.shape != (logits.shape[0], *logits.shape[2:]):
        raise ValueError(f"logits must be (B, K, h, w) and labels (B, h, w), got {tuple(logits.shape)} "
                         f"and {tuple(labels.shape)}")


def _flat(logits: torch.Tensor, labels: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """(N, K) softmax probabilities and (N, K) float one-hot labels of every pixel of the batch."""
    k = logits.shape[1]
    probs = logits.float().softmax(dim=1).permute(0, 2, 3, 1).reshape(-1, k)
    onehot = torch.nn.functional.one_hot(labels.reshape(-1).long(), k).to(probs.dtype)
    return probs, onehot


def soft_dice_loss(logits: torch.Tensor, labels: torch.Tensor, eps: float = 1.0) -> torch.Tensor:
    """Mean over the classes present in ``labels`` of ``1 - soft Dice``, over the whole batch.

    Args:
        logits: raw class scores.
        labels: class indices in ``[0, K)``.
        eps: smoothing added to the numerator and the denominator.

    Shape:
        - logits: :math:`(B, K, h, w)`; labels: :math:`(B, h, w)` integer.
        - Returns: a scalar in [0, 1] (0: a perfect prediction).
    """
    _check(logits, labels)
    probs, onehot = _flat(logits, labels)
    inter = (probs * onehot).sum(0)
    dice = (2 * inter + eps) / (probs.sum(0) + onehot.sum(0) + eps)
    present = onehot.sum(0) > 0
    return (1 - dice[present]).mean()


def lovasz_softmax_loss(logits: torch.Tensor, labels: torch.Tensor) -> torch.Tensor:
    """Mean over the classes present in ``labels`` of the Lovász extension of ``1 - IoU``, over the batch.

    Args:
        logits: raw class scores.
        labels: class indices in ``[0, K)``.

    Shape:
        - logits: :math:`(B, K, h, w)`; labels: :math:`(B, h, w)` integer.
        - Returns: a scalar in [0, 1] (0: a perfect prediction).
    """
    _check(logits, labels)
    probs, onehot = _flat(logits, labels)
    losses = []
    for k in torch.nonzero(onehot.sum(0) > 0).flatten().tolist():
        fg = onehot[:, k]
        errors, order = (fg - probs[:, k]).abs().sort(descending=True)
        fg_sorted = fg[order]
        positives = fg_sorted.sum()
        # Jaccard loss of the first i sorted pixels predicted as class k, for i = 1..N
        intersection = positives - fg_sorted.cumsum(0)
        union = positives + (1 - fg_sorted).cumsum(0)
        jaccard = 1 - intersection / union
        grad = torch.cat([jaccard[:1], jaccard[1:] - jaccard[:-1]])
        losses.append(torch.dot(errors, grad))
    return torch.stack(losses).mean()


__all__ = ["lovasz_softmax_loss", "soft_dice_loss"]

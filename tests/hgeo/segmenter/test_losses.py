"""The overlap losses (``hgeo.segmenter.losses``): known values on tiny tensors and finite gradients."""

import pytest
import torch

from hgeo.segmenter.losses import lovasz_softmax_loss, soft_dice_loss

LOSSES = (soft_dice_loss, lovasz_softmax_loss)


def _logits(labels: torch.Tensor, k: int, scale: float = 30.0) -> torch.Tensor:
    """(B, k, h, w) logits that put almost all probability on ``labels``."""
    return scale * torch.nn.functional.one_hot(labels, k).permute(0, 3, 1, 2).float()


@pytest.mark.parametrize("loss", LOSSES)
def test_perfect_prediction_is_about_zero_and_a_wrong_one_about_one(loss):
    labels = torch.tensor([[[0, 0, 1, 2], [0, 0, 1, 2], [0, 3, 3, 2]]])  # a thin class 1
    labels = labels.repeat_interleave(8, 1).repeat_interleave(8, 2)  # (1, 24, 32): Dice's smoothing is small
    assert loss(_logits(labels, 4), labels).item() < 1e-3
    wrong = (labels + 1) % 4  # every pixel predicted as another class
    assert loss(_logits(wrong, 4), labels).item() > 0.95
    # absent classes do not count: the same labels with two more (never present) classes
    assert loss(_logits(labels, 6), labels).item() < 1e-3


def test_dice_known_value_on_a_half_right_thin_class():
    labels = torch.tensor([[[0, 0, 0, 1]]])
    pred = torch.tensor([[[0, 0, 1, 1]]])  # class 1: 1 of 2 predicted pixels right
    # with the smoothing eps = 1: class 0: inter 2, |p| 2, |y| 3 -> dice (4 + 1) / (5 + 1);
    # class 1: inter 1, |p| 2, |y| 1 -> dice (2 + 1) / (3 + 1)
    expected = 1 - ((5 / 6) + (3 / 4)) / 2
    assert soft_dice_loss(_logits(pred, 2, scale=50.0), labels).item() == pytest.approx(expected, abs=1e-4)


def test_lovasz_equals_one_minus_iou_on_a_hard_prediction():
    labels = torch.tensor([[[0, 0, 0, 1]]])
    pred = torch.tensor([[[0, 0, 1, 1]]])
    # on (near) one-hot probabilities the Lovász extension is the Jaccard loss: class 0 IoU 2/3, class 1 IoU 1/2
    expected = 1 - ((2 / 3) + (1 / 2)) / 2
    assert lovasz_softmax_loss(_logits(pred, 2, scale=50.0), labels).item() == pytest.approx(expected, abs=1e-4)


@pytest.mark.parametrize("loss", LOSSES)
def test_gradients_are_finite_and_lower_the_loss(loss):
    torch.manual_seed(0)
    labels = torch.randint(0, 5, (2, 6, 7))
    logits = torch.randn(2, 5, 6, 7, requires_grad=True)
    value = loss(logits, labels)
    value.backward()
    assert torch.isfinite(logits.grad).all() and logits.grad.abs().sum() > 0
    with torch.no_grad():
        assert loss(logits - 0.5 * logits.grad / logits.grad.abs().max(), labels) < value


@pytest.mark.parametrize("loss", LOSSES)
def test_shapes_are_checked(loss):
    with pytest.raises(ValueError, match=r"\(B, K, h, w\)"):
        loss(torch.zeros(1, 3, 4, 4), torch.zeros(1, 4, 5, dtype=torch.long))

"""What stops a training run, as one line for the CLI: the error types and the translation of what
the data, the model or the file system raised into them."""

from __future__ import annotations

from pathlib import Path


class TrainingError(RuntimeError):
    """A run that cannot start or continue; the message is one line for the CLI."""


class NonFiniteLoss(TrainingError):
    """The loss became NaN/inf; the last good checkpoint was kept."""


def first_line(error: BaseException) -> str:
    """The first line of `error`'s message, or its type name when the message is empty."""
    text = str(error).strip()
    return text.splitlines()[0] if text else type(error).__name__


def kept(ckpt_path: Path, saved_step: int | None) -> str:
    """What a stopped run leaves: 'kept the last good checkpoint PATH (step N)' or 'no checkpoint written'."""
    if saved_step is None:
        return 'no checkpoint written'
    return f'kept the last good checkpoint {ckpt_path} (step {saved_step})'


def failed_step(error: BaseException, step: int, ckpt_path: Path, saved_step: int | None) -> BaseException:
    """The error to raise for `error` raised in optimiser step `step`: data and file errors (OSError,
    KeyError, ValueError) become one `TrainingError` line naming the last good checkpoint; anything
    else is returned as it is."""
    if isinstance(error, (OSError, KeyError, ValueError)) and not isinstance(error, TrainingError):
        return TrainingError(f'step {step}: {type(error).__name__}: {first_line(error)}; stopped, '
                             f'{kept(ckpt_path, saved_step)}')
    return error


def unreadable_first_frame(error: BaseException, ds, data_root) -> TrainingError:
    """`error`, raised loading the first training frame of `ds`, as one line naming the frame."""
    while hasattr(ds, 'ds'):  # the dataset inside MemoryCache / WithLaneGroups
        ds = ds.ds
    token = getattr(ds, 'tokens', [None])[0]
    where = f' ({"/".join(token)})' if token else ''
    return TrainingError(f'cannot load the first training frame{where} of {data_root}: {first_line(error)}')

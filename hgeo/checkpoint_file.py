"""Reading a torch checkpoint file safely, and the git revision stored in every checkpoint.

``load_checkpoint`` uses ``torch.load(weights_only=True)``: tensors, containers, numbers and strings
only, so a hostile file cannot run code. Anything else is refused with one line naming the global
and the command that converts a file one trusts (``python -m hgeo.train.checkpoint --convert``).
Both the topology model's checkpoints (``hgeo.train.checkpoint``) and the segmenter's
(``hgeo.segmenter.checkpoint``) are read through here.
"""

from __future__ import annotations

import pickle
import re
import subprocess
from pathlib import Path

import torch


class CheckpointError(ValueError):
    """A checkpoint that cannot be loaded safely, or is unreadable; one line naming the file."""


def git_revision() -> str:
    root = Path(__file__).resolve().parents[1]  # the checkout holding the hgeo package
    try:
        rev = subprocess.run(['git', 'rev-parse', 'HEAD'], cwd=root, capture_output=True, text=True, check=False,
                             timeout=10).stdout.strip()
        dirty = subprocess.run(['git', 'status', '--porcelain', '--untracked-files=no'], cwd=root,
                               capture_output=True, text=True, timeout=10, check=False).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return 'unknown'
    return (rev + ('-dirty' if dirty else '')) if rev else 'unknown'


def _head(error: Exception) -> str:
    """The line of torch's (often multi-paragraph) message that says what went wrong."""
    text = str(error)
    text = text.split('WeightsUnpickler error:', 1)[-1]  # weights_only: the cause follows this
    lines = [line.strip() for line in text.splitlines() if line.strip()]
    return lines[0][:160] if lines else type(error).__name__


def _refused_global(error: Exception) -> str | None:
    found = re.search(r'GLOBAL (\S+)', str(error))
    return found.group(1).rstrip('.,') if found else None


def load_checkpoint(path) -> dict:
    """The checkpoint at ``path``, loaded with ``weights_only=True`` (no code runs).

    Raises:
        FileNotFoundError: no file at ``path``.
        CheckpointError: one line naming the file: it holds something other than tensors,
            containers, numbers and strings (with how to convert it if it is trusted), or it is
            not a checkpoint at all.
    """
    path = Path(path)
    try:
        state = torch.load(path, map_location='cpu', weights_only=True)
    except FileNotFoundError:
        raise
    except pickle.UnpicklingError as e:
        name = _refused_global(e)
        if name is None:
            raise CheckpointError(f'cannot read checkpoint {path}: not a weights_only checkpoint ({_head(e)})') from None
        raise CheckpointError(f'refused to load checkpoint {path}: it holds the global {name}; if the file is '
                              'your own, convert it: python -m hgeo.train.checkpoint --convert OLD.pt NEW.pt') from None
    except (RuntimeError, OSError, EOFError, ValueError, TypeError, AttributeError, KeyError, IndexError) as e:
        raise CheckpointError(f'cannot read checkpoint {path}: {type(e).__name__}: {_head(e)}') from None
    if not isinstance(state, dict):
        raise CheckpointError(f'checkpoint {path}: expected a dict of states, got {type(state).__name__}')
    return state

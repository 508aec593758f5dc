"""Checkpoints: model/optimizer/scheduler/step/RNG states, the flat config and the git revision."""

from __future__ import annotations

import os
import random
import subprocess
from pathlib import Path

import numpy as np
import torch


def git_revision() -> str:
    root = Path(__file__).resolve().parents[2]
    try:
        rev = subprocess.run(['git', 'rev-parse', 'HEAD'], cwd=root, capture_output=True, text=True, check=False,
                             timeout=10).stdout.strip()
        dirty = subprocess.run(['git', 'status', '--porcelain', '--untracked-files=no'], cwd=root,
                               capture_output=True, text=True, timeout=10, check=False).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return 'unknown'
    return (rev + ('-dirty' if dirty else '')) if rev else 'unknown'


def rng_state() -> dict:
    state = {'python': random.getstate(), 'numpy': np.random.get_state(), 'torch': torch.get_rng_state()}
    if torch.cuda.is_available():
        state['cuda'] = torch.cuda.get_rng_state_all()
    return state


def set_rng_state(state: dict) -> None:
    random.setstate(state['python'])
    np.random.set_state(state['numpy'])
    torch.set_rng_state(state['torch'])
    if 'cuda' in state and torch.cuda.is_available():
        torch.cuda.set_rng_state_all(state['cuda'])


def unwrap(model: torch.nn.Module) -> torch.nn.Module:
    model = getattr(model, 'module', model)  # DDP
    return getattr(model, '_orig_mod', model)  # torch.compile


def save_checkpoint(path, *, model, optimizer, scheduler, step: int, config_flat: dict, extra: dict | None = None,
                    revision: str | None = None, rng_ranks: list | None = None) -> None:
    """Atomically write a checkpoint (a reader never sees half a file).

    ``rng`` is this process's RNG state; under DDP ``rng_ranks`` holds every rank's (index = rank)."""
    path = Path(path)
    state = {
        'model': unwrap(model).state_dict(),
        'optimizer': optimizer.state_dict() if optimizer is not None else None,
        'scheduler': scheduler.state_dict() if scheduler is not None else None,
        'step': step,
        'rng': rng_state(),
        'config': config_flat,
        'git_revision': revision or git_revision(),
        'extra': extra or {},
    }
    if rng_ranks is not None:
        state['rng_ranks'] = rng_ranks
    tmp = path.with_suffix(path.suffix + '.tmp')
    torch.save(state, tmp)
    os.replace(tmp, path)


def load_checkpoint(path) -> dict:
    return torch.load(Path(path), map_location='cpu', weights_only=False)

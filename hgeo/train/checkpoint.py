"""Checkpoints: model/optimizer/scheduler/step/RNG states, the flat config and the git revision.

A checkpoint is loaded with ``torch.load(weights_only=True)``: tensors, containers, numbers and
strings only, so a hostile file cannot run code. What we write needs nothing else (the numpy
RNG state is stored as plain ints). Anything else (a checkpoint holding the numpy RNG state as an
array, numpy scalars) is refused with one line that says how to convert a file one trusts:

    python -m hgeo.train.checkpoint --convert OLD.pt NEW.pt
"""

from __future__ import annotations

import argparse
import io
import os
import pickle
import random
import sys
import typing
from pathlib import Path

import numpy as np
import torch

from hgeo.checkpoint_file import (  # re-exported: the checkpoint API in one place
    CheckpointError,
    git_revision,
    load_checkpoint,
)
from hgeo.train.config import Config
from hgeo.train.factory import build_model
from simdata.files import atomic_write


def rng_state() -> dict:
    """This process's RNG states (python, numpy, torch, cuda) in types ``weights_only`` loading accepts."""
    name, keys, pos, has_gauss, cached = np.random.get_state()
    numpy_state = (name, [int(k) for k in keys], int(pos), int(has_gauss), float(cached))
    state = {'python': random.getstate(), 'numpy': numpy_state, 'torch': torch.get_rng_state()}
    if torch.cuda.is_available():
        state['cuda'] = torch.cuda.get_rng_state_all()
    return state


def set_rng_state(state: dict) -> None:
    random.setstate(state['python'])
    name, keys, pos, has_gauss, cached = state['numpy']
    np.random.set_state((name, np.asarray(keys, dtype=np.uint32), pos, has_gauss, cached))
    torch.set_rng_state(state['torch'])
    if 'cuda' in state and torch.cuda.is_available():
        torch.cuda.set_rng_state_all(state['cuda'])


def unwrap(model: torch.nn.Module) -> torch.nn.Module:
    model = getattr(model, 'module', model)  # DDP
    return getattr(model, '_orig_mod', model)  # torch.compile


def _atomic_save(state: dict, path: Path) -> None:
    """``torch.save`` through `simdata.files.atomic_write` (a reader never sees half a file)."""
    buf = io.BytesIO()
    torch.save(state, buf)
    atomic_write(path, buf.getvalue())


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
    _atomic_save(state, path)


def _plain(value):
    """``value`` with numpy scalars as Python numbers and paths as strings, containers walked."""
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, os.PathLike):
        return os.fspath(value)
    if isinstance(value, dict):
        return type(value)((k, _plain(v)) for k, v in value.items())
    if isinstance(value, (list, tuple)) and not hasattr(value, '_fields'):
        return type(value)(_plain(v) for v in value)
    return value


def convert_checkpoint(src, dst) -> None:
    """Rewrite the trusted checkpoint ``src`` as ``dst`` in the form `load_checkpoint` reads.

    ``src`` is loaded with ``weights_only=False``: it runs whatever code the file holds, so only
    convert files you made yourself. Numpy RNG states become plain ints, numpy scalars Python
    numbers and paths strings; anything else is kept, and if it still cannot be loaded safely,
    the check of ``dst`` names it.
    """
    state = torch.load(Path(src), map_location='cpu', weights_only=False)
    if not isinstance(state, dict):
        raise CheckpointError(f'checkpoint {src}: expected a dict of states, got {type(state).__name__}')
    for rng in [state.get('rng'), *(state.get('rng_ranks') or [])]:
        if isinstance(rng, dict) and isinstance(rng.get('numpy'), tuple):
            name, keys, pos, has_gauss, cached = rng['numpy']
            rng['numpy'] = (name, [int(k) for k in keys], int(pos), int(has_gauss), float(cached))
    state = _plain(state)
    dst = Path(dst)
    _atomic_save(state, dst)
    load_checkpoint(dst)


def load_model(ckpt_path, device='cpu', model_factory=None):
    """(model in eval mode, Config, checkpoint dict) from a checkpoint.

    ``model_factory(model_cfg) -> (model, criterion, loss weights)``; default
    `hgeo.train.factory.build_model`.
    """
    state = load_checkpoint(ckpt_path)
    cfg = Config.from_flat(state['config'], f'{ckpt_path} config')
    model, _, _ = (model_factory or build_model)(cfg.model)
    unwrap(model).load_state_dict(state['model'])
    model.to(device).eval()
    return model, cfg, state


class InitReport(typing.NamedTuple):
    """What `init_from` took from a checkpoint.

    Attributes:
        path: the checkpoint.
        loaded: names of the tensors copied into the model.
        mismatched: ``(name, shape in the checkpoint, shape in the model)`` of tensors both have in
            other shapes (another camera count: ``bev_encoder.cam_embed``; another head size).
        missing: names of the model's tensors the checkpoint lacks (they keep their initialisation).
        unexpected: names of the checkpoint's tensors the model lacks.
    """

    path: str
    loaded: tuple[str, ...]
    mismatched: tuple[tuple[str, tuple[int, ...], tuple[int, ...]], ...]
    missing: tuple[str, ...]
    unexpected: tuple[str, ...]

    def lines(self) -> list[str]:
        """The report, one line per group (the skipped tensors by name)."""
        total = len(self.loaded) + len(self.mismatched) + len(self.missing)
        out = [f'--init-from {self.path}: loaded {len(self.loaded)} of the model\'s {total} tensors']
        if self.mismatched:
            out.append('  skipped (shape): ' + ', '.join(f'{n} {list(a)} -> {list(b)}' for n, a, b in self.mismatched))
        if self.missing:
            out.append('  not in the checkpoint (initialised): ' + ', '.join(self.missing))
        if self.unexpected:
            out.append('  not in the model (ignored): ' + ', '.join(self.unexpected))
        return out


def init_from(model: torch.nn.Module, path) -> InitReport:
    """Copy into ``model`` the tensors of the checkpoint at ``path`` (``weights_only`` loading) whose
    name and shape match, e.g. a run pretrained on synthetic data for fine-tuning on OpenLane-V2;
    the others keep their initialisation and are reported.

    Raises:
        CheckpointError: no readable checkpoint at ``path``, or one without a ``model`` state dict;
            one line naming the file.
    """
    try:
        state = load_checkpoint(path)
    except FileNotFoundError:
        raise CheckpointError(f'--init-from: no checkpoint at {path}') from None
    weights = state.get('model')
    if not isinstance(weights, dict) or not all(torch.is_tensor(v) for v in weights.values()):
        raise CheckpointError(f'--init-from: {path} has no model state dict (key "model": expected '
                              '{name: tensor}, as hgeo train writes)')
    own = unwrap(model).state_dict()
    take, mismatched = {}, []
    for name, value in weights.items():
        if name in own:
            if tuple(value.shape) == tuple(own[name].shape):
                take[name] = value
            else:
                mismatched.append((name, tuple(value.shape), tuple(own[name].shape)))
    unwrap(model).load_state_dict(take, strict=False)
    return InitReport(str(path), tuple(take), tuple(mismatched),
                      tuple(n for n in own if n not in weights), tuple(n for n in weights if n not in own))


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog='python -m hgeo.train.checkpoint',
                                     description='convert a trusted checkpoint for weights_only loading')
    parser.add_argument('--convert', nargs=2, metavar=('OLD', 'NEW'), required=True)
    args = parser.parse_args(argv)
    try:
        convert_checkpoint(*args.convert)
    except (OSError, CheckpointError, pickle.UnpicklingError, RuntimeError) as e:
        print(f'hgeo checkpoint: {" ".join(str(e).split())}', file=sys.stderr)
        return 2
    print(f'wrote {args.convert[1]}')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())

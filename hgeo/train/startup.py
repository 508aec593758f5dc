"""What a run reads before it touches its folder, so that bad input fails at start-up in one line:
the checkpoint a `--resume` continues, the training frames, the train split's cameras, and the
weights of `--init-from`."""

from __future__ import annotations

import sys
from pathlib import Path

from hgeo.train.checkpoint import load_checkpoint
from hgeo.train.errors import TrainingError, unreadable_first_frame
from hgeo.train.lane_groups import WithLaneGroups
from hgeo.train.memory_cache import MemoryCache


def saved_state(ckpt_path: Path, flat: dict) -> dict:
    """The checkpoint a `--resume` continues; refused when its config differs from `flat`."""
    if not ckpt_path.exists():
        raise TrainingError(f'--resume: no checkpoint at {ckpt_path}')
    saved = load_checkpoint(ckpt_path)
    if saved['config'] != flat:
        diff = sorted(k for k in set(flat) | set(saved['config']) if flat.get(k) != saved['config'].get(k))
        raise TrainingError(f'--resume: config differs from {ckpt_path} at {diff[0]} '
                            f'({saved["config"].get(diff[0])!r} in the checkpoint, {flat.get(diff[0])!r} now)')
    return saved


def training_set(cfg, data_root, dataset=None):
    """The training frames (`dataset`, or the train split of `data_root`), with their GT lanes' GCL
    groups (`WithLaneGroups`, when the centerline model's contrastive term is on), in a `MemoryCache` with
    `train.cache_in_memory`, first frame loaded (so that unreadable data fails here). One warning
    line on stderr when frames will compute their prior at every load (no prior cache, not in memory)."""
    ds = dataset if dataset is not None else _train_split(cfg, data_root)
    if len(ds) == 0:
        raise TrainingError(f'no training frames in {data_root}')
    if cfg.train.frames:
        if cfg.train.frames > len(ds):
            raise TrainingError(f'{cfg.source}: train.frames = {cfg.train.frames}, but the train split of '
                                f'{data_root} has {len(ds)} frames; expected at most {len(ds)}')
        ds = FirstFrames(ds, cfg.train.frames)
    _warn_uncached_priors(ds, cfg)
    gcl = getattr(cfg.model, 'gcl', None)
    if gcl is not None and gcl.contrastive and getattr(cfg.model, 'task', 'centerline') == 'centerline':
        ds = WithLaneGroups(ds, gcl)  # the GT centerlines' GCL groups, once per frame (`Batch.lane_groups`)
    if cfg.train.cache_in_memory:
        ds = MemoryCache(ds)
    try:
        ds[0]
    except (OSError, KeyError, ValueError, TypeError) as e:
        raise unreadable_first_frame(e, ds, data_root) from None
    return ds


class FirstFrames:
    """The first `n` frames of a dataset (`train.frames`), its other attributes passed through.

    Args:
        dataset: indexable, with `len`.
        n: frames kept, `1 <= n <= len(dataset)`.
    """

    def __init__(self, dataset, n: int):
        self.ds, self.n = dataset, n  # `ds`: the name the wrappers of a split share (`unreadable_first_frame`)

    def __len__(self) -> int:
        return self.n

    def __getitem__(self, i: int):
        if not -self.n <= i < self.n:
            raise IndexError(f'frame {i} of {self.n}')
        return self.ds[i % self.n]

    def __getattr__(self, name):
        if name == 'ds':  # not set yet (e.g. while unpickling in a loader worker)
            raise AttributeError(name)
        return getattr(self.ds, name)


def _warn_uncached_priors(ds, cfg) -> None:
    count = getattr(ds, 'uncached_priors', None)
    n = count() if count and not cfg.train.cache_in_memory else 0  # in memory: computed once per frame
    if n:
        how = ('prior.cache is off' if not cfg.data.prior.cache else
               f'no prior cache for this config (`hgeo prior {ds.root}` with the same [data] settings, or '
               '`hgeo experiment prepare`, writes it)')
        print(f'warning: {n} of {len(ds)} training frames compute their {cfg.data.prior.source!r} prior at every '
              f'load: {how}; training is slower', file=sys.stderr, flush=True)


def _train_split(cfg, data_root):
    from hgeo.train.factory import build_dataset
    try:
        return build_dataset(cfg, data_root, 'train')
    except (FileNotFoundError, ValueError) as e:
        raise TrainingError(f'cannot read the train split of {data_root}: {e}') from None


def with_cameras(cfg, data_root, dataset, resume: bool, init_from):
    """`cfg` with the train split's camera list (`hgeo.data.dataset.with_dataset_cameras`), so the
    run's config names them; a run on a ready `dataset` keeps `cfg`. Refuses `--init-from` with `--resume`."""
    if init_from and resume:
        raise TrainingError(f'--init-from {init_from} starts a new run from other weights, --resume continues '
                            'this run: pass one of them')
    if dataset is not None:
        return cfg
    from hgeo.data.dataset import with_dataset_cameras
    try:
        return with_dataset_cameras(cfg, data_root, 'train')
    except (OSError, ValueError) as e:
        raise TrainingError(f'cannot read the train split of {data_root}: {" ".join(str(e).split())}') from None


def init_weights(model, path, main: bool):
    """Load the matching weights of checkpoint `path` into `model` (`hgeo.train.checkpoint.init_from`);
    print what was skipped when `main` (rank 0). Returns the `InitReport`."""
    from hgeo.train.checkpoint import init_from
    try:
        report = init_from(model, path)
    except ValueError as e:
        raise TrainingError(str(e)) from None
    if main:
        print('\n'.join(report.lines()), flush=True)
    return report

"""Training loop: AdamW + warmup/cosine, grad clipping, seeded, AMP/compile on CUDA, DDP via torchrun.

`train` runs a whole run: `start` builds a `TrainState` (model, optimiser, schedule, step; continued
from a checkpoint on `--resume`) and `step` does one optimiser step on a batch; the loop around it
logs, checkpoints and evaluates. The same seed gives the same losses and the same checkpoint, and a
resumed run continues bit for bit.

Run directory layout (`--out RUN`):
    RUN/last.pt        latest good checkpoint (model/optimizer/scheduler/step/RNG, flat config, git rev)
    RUN/config.json    the flat config of the run
    RUN/metrics.jsonl  one JSON object per logged step (and per in-training evaluation); a new run into a
                       folder of an old one starts it afresh, --resume appends
    RUN/tb/            TensorBoard events, when tensorboard is installed
"""

from __future__ import annotations

import json
import math
import os
import random
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from hgeo.train.checkpoint import (
    git_revision,
    load_checkpoint,
    rng_state,
    save_checkpoint,
    set_rng_state,
)
from hgeo.train.factory import build_model
from hgeo.train.schedule import warmup_cosine
from simdata.files import atomic_write


class TrainingError(RuntimeError):
    """A run that cannot start or continue; the message is one line for the CLI."""


class NonFiniteLoss(TrainingError):
    """The loss became NaN/inf; the last good checkpoint was kept."""


def seed_everything(seed: int) -> None:
    random.seed(seed)
    np.random.seed(seed % 2**32)
    torch.manual_seed(seed)


@dataclass
class Dist:
    rank: int = 0
    world: int = 1
    local_rank: int = 0

    @property
    def main(self) -> bool:
        return self.rank == 0


def init_distributed() -> Dist:
    world = int(os.environ.get('WORLD_SIZE', '1'))
    if world <= 1:
        return Dist()
    import torch.distributed as dist
    local = int(os.environ.get('LOCAL_RANK', '0'))
    if torch.cuda.is_available():
        torch.cuda.set_device(local)
    if not dist.is_initialized():
        dist.init_process_group('nccl' if torch.cuda.is_available() else 'gloo')
    return Dist(dist.get_rank(), world, local)


def weighted_total(losses: dict, weights) -> torch.Tensor:
    if weights is None:  # stand-in criteria (tests): plain sum
        return sum(losses.values())
    from hgeo.models.criterion import total_loss
    return total_loss(losses, weights)


class EpochSampler(torch.utils.data.Sampler):
    """Seeded per-epoch permutation (rank-strided under DDP) that can start mid-epoch (exact resume)."""

    def __init__(self, n: int, seed: int, rank: int = 0, world: int = 1):
        self.n, self.seed, self.rank, self.world = n, seed, rank, world
        self.epoch, self.start = 0, 0

    def set_position(self, epoch: int, start: int) -> None:
        self.epoch, self.start = epoch, start

    def per_rank(self) -> int:
        return math.ceil(self.n / self.world)

    def __iter__(self):
        g = torch.Generator().manual_seed(self.seed * 1000003 + self.epoch)
        order = torch.randperm(self.n, generator=g).tolist()
        total = self.per_rank() * self.world
        order = (order * (total // max(1, len(order)) + 1))[:total]  # pad like DistributedSampler
        mine = order[self.rank::self.world]
        return iter(mine[self.start:])

    def __len__(self) -> int:
        return self.per_rank() - self.start


class MemoryCache(torch.utils.data.Dataset):
    """Keeps each sample after its first load (single-process loading only)."""

    def __init__(self, ds):
        self.ds, self.items = ds, {}

    def __len__(self):
        return len(self.ds)

    def __getitem__(self, i):
        if i not in self.items:
            self.items[i] = self.ds[i]
        return self.items[i]


def _datasets(cfg, data_root, split):
    from hgeo.data import OpenLaneDataset
    try:
        return OpenLaneDataset(data_root, split, cfg.data)
    except (FileNotFoundError, ValueError) as e:
        raise TrainingError(f'cannot read the {split} split of {data_root}: {e}') from None


def _collate():
    from hgeo.data import collate
    return collate


def _tensorboard(path: Path):
    try:
        from torch.utils.tensorboard import SummaryWriter
    except Exception:  # noqa: BLE001 - tensorboard is optional
        return None
    try:
        return SummaryWriter(str(path))
    except Exception:  # noqa: BLE001
        return None


def _scalar(v) -> float:
    return float(v.detach()) if torch.is_tensor(v) else float(v)


def train(cfg, data_root, out_dir, *, resume: bool = False, stop_after: int | None = None,
          model_factory=None, dataset=None, progress: bool = True, device: str | None = None,
          init_from: str | None = None) -> dict:
    """Train `cfg` on `data_root`'s train split into `out_dir`.

    Args:
        cfg: `hgeo.config.Config`.
        resume: continue from `out_dir/last.pt` exactly (same data order, RNG, optimiser state).
        stop_after: stop once this global step is reached (tests: interrupt a run); the schedule
            still follows `cfg.train.steps`.
        model_factory: `f(model_cfg) -> (model, criterion, weights)` (tests); the real model by default.
        dataset: a ready training dataset (tests); `OpenLaneDataset(data_root, 'train', cfg.data)` by default.
        init_from: a new run starts from this checkpoint's weights where names and shapes match
            (`hgeo.train.checkpoint.init_from`; the skipped ones are printed and returned).

    Returns:
        {'step', 'loss', 'checkpoint', 'seconds'} of the finished run (and 'init_from', the
        `InitReport`, when given).

    Raises:
        NonFiniteLoss: a NaN/inf loss; `out_dir/last.pt` still holds the last good state.
        TrainingError: anything else that stops the run, as one line.
    """
    tc = cfg.train
    dist = init_distributed()
    cfg = _with_cameras(cfg, data_root, dataset, resume, init_from)
    run = _Run(cfg, data_root, Path(out_dir), cfg.flat(), dist)
    saved = _saved_state(run.ckpt_path, run.flat) if resume else None

    seed_everything(tc.seed + dist.rank)
    if device is None:
        device = f'cuda:{dist.local_rank}' if torch.cuda.is_available() else 'cpu'
    dev = torch.device(device)
    mkldnn_before = torch.backends.mkldnn.enabled
    if dev.type == 'cpu' and not tc.cpu_mkldnn:
        torch.backends.mkldnn.enabled = False  # see TrainConfig.cpu_mkldnn
    try:
        # start-up: everything that can fail on bad input runs before the run folder is touched
        ds = _training_set(cfg, data_root, dataset)
        sampler = EpochSampler(len(ds), tc.seed, dist.rank, dist.world)
        per_epoch = math.ceil(sampler.per_rank() / tc.batch_size)
        total = tc.epochs * per_epoch if tc.epochs > 0 else tc.steps
        state = start(cfg, dist, dev, total, saved, model_factory)
        report = _init_from(state, init_from) if init_from else None
        run.revision = git_revision()
        _wrap(state, tc)
        run.open(state, new=saved is None)
        result = _loop(run, state, ds, sampler, per_epoch, total if stop_after is None else min(total, stop_after),
                       progress)
        return {**result, 'init_from': report} if report else result
    finally:
        torch.backends.mkldnn.enabled = mkldnn_before


@dataclass
class TrainState:
    """What a run carries from one optimiser step to the next.

    Attributes:
        model: the bare model (its state dict is the checkpoint's).
        train_model: what a step calls: `model`, or its DDP / `torch.compile` wrapper.
        criterion: `criterion(outputs, batch) -> {name: loss}`.
        weights: the loss weights (`ModelConfig.loss_weights`; None: the plain sum).
        optimizer: AdamW over `param_groups`.
        scheduler: the warmup-cosine schedule, stepped once per optimiser step.
        dist: this process's place in the DDP group.
        device: where the model and the batches live.
        step: optimiser steps done (the global step).
        scaler: the AMP gradient scaler (a no-op unless float16 autocast).
        amp_dtype: the autocast dtype, used when `use_amp`.
        use_amp: autocast on (`train.amp` on CUDA).
    """

    model: torch.nn.Module
    train_model: torch.nn.Module
    criterion: object
    weights: object
    optimizer: torch.optim.Optimizer
    scheduler: object
    dist: Dist
    device: torch.device
    step: int = 0
    scaler: object = None
    amp_dtype: torch.dtype = torch.float16
    use_amp: bool = False


@dataclass
class StepResult:
    """One optimiser step: the total loss and its parts, the gradient norm before clipping, the lr used."""

    loss: torch.Tensor
    losses: dict
    grad_norm: torch.Tensor
    lr: float


def start(cfg, dist: Dist, device: torch.device, total: int, saved: dict | None = None,
          model_factory=None) -> TrainState:
    """The model, criterion, optimiser and schedule of `cfg` on `device`, continued from the
    checkpoint `saved` (model, optimiser, scheduler, step and this rank's RNG) when given.

    Raises:
        TrainingError: the model cannot be built from `cfg.model`.
    """
    tc = cfg.train
    try:
        model, criterion, weights = (model_factory or build_model)(cfg.model)
    except (ValueError, TypeError, AssertionError, RuntimeError) as e:  # e.g. a negative size in the config
        raise TrainingError(f'cannot build the model of {cfg.source}: {e}') from None
    model.to(device)
    if hasattr(criterion, 'to'):
        criterion.to(device)
    optimizer = torch.optim.AdamW(param_groups(model, tc), lr=tc.lr)
    scheduler = warmup_cosine(optimizer, total, tc.warmup_steps, tc.min_lr_ratio)
    state = TrainState(model, model, criterion, weights, optimizer, scheduler, dist, device)
    if saved is not None:
        model.load_state_dict(saved['model'])
        optimizer.load_state_dict(saved['optimizer'])
        scheduler.load_state_dict(saved['scheduler'])
        state.step = int(saved['step'])
        ranks = saved.get('rng_ranks')  # one RNG state per rank when the run was saved under DDP
        set_rng_state(ranks[dist.rank] if ranks and len(ranks) == dist.world else saved['rng'])
    return state


def _wrap(state: TrainState, tc) -> None:
    """DDP (several processes), `torch.compile` and AMP (CUDA) around `state.model`."""
    cuda = state.device.type == 'cuda'
    if state.dist.world > 1:
        from torch.nn.parallel import DistributedDataParallel
        # find_unused_parameters: some heads get no gradient in some steps (e.g. a batch whose frames have
        # no matched traffic element), so the set of used parameters changes from step to step
        state.train_model = DistributedDataParallel(state.model, device_ids=[state.dist.local_rank] if cuda else None,
                                                    find_unused_parameters=True)
    if tc.compile and cuda:
        state.train_model = torch.compile(state.train_model)
    state.amp_dtype = torch.bfloat16 if cuda and torch.cuda.is_bf16_supported() else torch.float16
    state.use_amp = tc.amp and cuda
    state.scaler = torch.amp.GradScaler('cuda', enabled=state.use_amp and state.amp_dtype == torch.float16)


def step(state: TrainState, batch, tc, ckpt_path: Path) -> StepResult:
    """One optimiser step on `batch`: views dropped (`train.drop_views`), forward, loss, backward,
    gradient clipping, AdamW and schedule; `state.step` advances by one.

    Raises:
        NonFiniteLoss: the loss (on any rank) or the gradient norm is NaN/inf; nothing was updated,
            and the message names the last good checkpoint at `ckpt_path`.
    """
    dist, cuda = state.dist, state.device.type == 'cuda'
    if tc.drop_views > 0:
        batch = _drop_random_views(batch, tc, state.step)
    batch = batch.to(state.device, non_blocking=cuda)
    dn = _denoising_queries(state, batch, tc)
    with torch.autocast(state.device.type, dtype=state.amp_dtype, enabled=state.use_amp):
        outputs = state.train_model(batch) if dn is None else state.train_model(batch, denoise=dn)
    losses = state.criterion(outputs, batch)
    loss = weighted_total(losses, state.weights)
    if not _finite_everywhere(loss, dist):  # collective: every rank stops together
        parts = ', '.join(f'{k}={_scalar(v):.4g}' for k, v in losses.items())
        raise NonFiniteLoss(f'loss is {_scalar(loss)} at step {state.step + 1} ({parts}); stopped, '
                            f'kept the last good checkpoint {ckpt_path} (step {_good_step(ckpt_path)})')
    optimizer = state.optimizer
    optimizer.zero_grad(set_to_none=True)
    state.scaler.scale(loss).backward()
    state.scaler.unscale_(optimizer)
    params = [p for g in optimizer.param_groups for p in g['params']]
    grad_norm = torch.nn.utils.clip_grad_norm_(params, tc.grad_clip if tc.grad_clip > 0 else float('inf'))
    if not torch.isfinite(grad_norm):
        raise NonFiniteLoss(f'gradient norm is {float(grad_norm)} at step {state.step + 1}; stopped, '
                            f'kept the last good checkpoint {ckpt_path} (step {_good_step(ckpt_path)})')
    lr = optimizer.param_groups[0]['lr']
    state.scaler.step(optimizer)
    state.scaler.update()
    state.scheduler.step()
    state.step += 1
    return StepResult(loss, losses, grad_norm, lr)


def _denoising_queries(state: TrainState, batch, tc):
    """The step's noised GT lanes when the model has denoising queries (``model.denoise.groups``), else
    None; seeded by the run's seed and the step, so a resumed run draws the same noise."""
    cfg = getattr(state.model, 'cfg', None)
    dn = getattr(cfg, 'denoise', None)
    if dn is None or not dn.groups:
        return None
    from hgeo.models.denoising import noised_lanes
    gen = torch.Generator().manual_seed(tc.seed * 1_000_003 + state.step)
    return noised_lanes(batch.lanes, batch.lane_valid, dn, cfg, gen)


def _good_step(ckpt_path: Path):
    return load_checkpoint(ckpt_path)['step'] if ckpt_path.exists() else None


def _saved_state(ckpt_path: Path, flat: dict) -> dict:
    """The checkpoint a `--resume` continues; refused when its config differs from `flat`."""
    if not ckpt_path.exists():
        raise TrainingError(f'--resume: no checkpoint at {ckpt_path}')
    saved = load_checkpoint(ckpt_path)
    if saved['config'] != flat:
        diff = sorted(k for k in set(flat) | set(saved['config']) if flat.get(k) != saved['config'].get(k))
        raise TrainingError(f'--resume: config differs from {ckpt_path} at {diff[0]} '
                            f'({saved["config"].get(diff[0])!r} in the checkpoint, {flat.get(diff[0])!r} now)')
    return saved


def _training_set(cfg, data_root, dataset):
    """The training frames (`dataset`, or the train split of `data_root`), first frame loaded."""
    ds = dataset if dataset is not None else _datasets(cfg, data_root, 'train')
    if len(ds) == 0:
        raise TrainingError(f'no training frames in {data_root}')
    _warn_uncached_priors(ds, cfg)
    if getattr(cfg.model, 'gcl', None) is not None and cfg.model.gcl.contrastive:
        from hgeo.train.lane_groups import WithLaneGroups
        ds = WithLaneGroups(ds, cfg.model.gcl)
    if cfg.train.cache_in_memory:
        ds = MemoryCache(ds)
    _probe_first_frame(ds, data_root)
    return ds


def _warn_uncached_priors(ds, cfg) -> None:
    """One warning line when training frames will compute their prior at every load (no prior cache)."""
    count = getattr(ds, 'uncached_priors', None)
    n = count() if count else 0
    if n:
        how = ('prior.cache is off' if not cfg.data.prior.cache else
               f'no prior cache for this config (run `hgeo prior {ds.root}` first)')
        print(f'warning: {n} of {len(ds)} training frames compute their {cfg.data.prior.source!r} prior at every '
              f'load: {how}; training is slower', file=sys.stderr, flush=True)


def _with_cameras(cfg, data_root, dataset, resume: bool, init_from):
    """`cfg` with the train split's camera list (`hgeo.data.dataset.with_dataset_cameras`), so the
    run's config names them; a run on a ready `dataset` keeps `cfg`."""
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


def _init_from(state: TrainState, path):
    """Load the matching weights of checkpoint `path` into `state.model`; print what was skipped (rank 0)."""
    from hgeo.train.checkpoint import init_from
    try:
        report = init_from(state.model, path)
    except ValueError as e:
        raise TrainingError(str(e)) from None
    if state.dist.main:
        print('\n'.join(report.lines()), flush=True)
    return report


@dataclass
class _Run:
    """The run folder and what goes into it: `last.pt`, `config.json`, `metrics.jsonl`, TensorBoard."""

    cfg: object
    data_root: object
    out: Path
    flat: dict
    dist: Dist
    revision: str = 'unknown'
    created: _RunFolder | None = None
    log: object = None
    tb: object = None

    @property
    def ckpt_path(self) -> Path:
        return self.out / 'last.pt'

    def save(self, state: TrainState, at: int) -> None:
        """Write last.pt (rank 0). Under DDP every rank calls it at the same step: each rank's RNG
        state is gathered into the checkpoint, so that --resume continues every rank exactly."""
        extra_rng = _gather_rng(self.dist)
        if self.dist.main:
            save_checkpoint(self.ckpt_path, model=state.model, optimizer=state.optimizer, scheduler=state.scheduler,
                            step=at, config_flat=self.flat, revision=self.revision, rng_ranks=extra_rng)

    def open(self, state: TrainState, new: bool) -> None:
        """config.json, the step-0 checkpoint of a new run, and the log files (rank 0)."""
        self.created = _RunFolder(self.out) if self.dist.main and new else None
        try:
            if self.dist.main:
                self.out.mkdir(parents=True, exist_ok=True)
                _atomic_text(self.out / 'config.json',
                             json.dumps({'config': self.flat, 'git_revision': self.revision}, indent=2))
            if new:
                self.save(state, 0)  # a good checkpoint exists from the start
            # a new run starts its log afresh (an old run's lines in the folder are not this run's); a resumed one appends
            self.log = open(self.out / 'metrics.jsonl', 'w' if new else 'a') if self.dist.main else None  # noqa: SIM115 - closed by close()
            self.tb = _tensorboard(self.out / 'tb') if self.dist.main else None
        except OSError as e:
            if self.created:
                self.created.remove_new()
            raise TrainingError(f'cannot write the run folder {self.out}: {e}') from None

    def record(self, rec: dict) -> None:
        """One line of metrics.jsonl and its TensorBoard scalars."""
        if self.log:
            self.log.write(json.dumps(rec) + '\n')
            self.log.flush()
        if self.tb:
            for k, v in rec.items():
                if k not in ('step', 'epoch'):
                    self.tb.add_scalar(f'train/{k}', v, rec['step'])

    def close(self) -> None:
        if self.log:
            self.log.close()
            self.log = None
        if self.tb:
            self.tb.close()
            self.tb = None


def _loop(run: _Run, state: TrainState, ds, sampler: EpochSampler, per_epoch: int, end: int, progress: bool) -> dict:
    """Steps from `state.step` to `end`: log, checkpoint and evaluate at their intervals."""
    tc, dist = run.cfg.train, run.dist
    cuda = state.device.type == 'cuda'
    loader_kw = {'batch_size': tc.batch_size, 'sampler': sampler, 'collate_fn': _collate(), 'num_workers': tc.num_workers,
                 'pin_memory': cuda, 'drop_last': False}
    if tc.num_workers > 0:
        loader_kw['persistent_workers'] = False
    bar = None
    if progress and dist.main:
        from tqdm import tqdm
        bar = tqdm(total=end, initial=state.step, desc='train', unit='step', dynamic_ncols=True)
    t_start = time.perf_counter()
    last_loss = float('nan')
    state.model.train()
    first = state.step
    try:
        while state.step < end:
            epoch, in_epoch = divmod(state.step, per_epoch)
            sampler.set_position(epoch, in_epoch * tc.batch_size)
            # own generator: creating a loader must not draw from the global RNG (exact resume mid-epoch),
            # and worker seeds depend only on (seed, epoch)
            gen = torch.Generator().manual_seed(tc.seed * 7919 + epoch)
            loader = torch.utils.data.DataLoader(ds, generator=gen, **loader_kw)
            for batch in loader:
                if state.step >= end:
                    break
                t0 = time.perf_counter()
                done = step(state, batch, tc, run.ckpt_path)
                losses, last_loss = done.losses, float(done.loss.detach())
                logging = state.step % tc.log_interval == 0 or state.step == end
                if logging and dist.world > 1:  # the logged losses are the mean over the ranks
                    losses, last_loss = _mean_over_ranks(losses, done.loss)
                if cuda:
                    torch.cuda.synchronize(state.device)
                dt = time.perf_counter() - t0
                if logging:
                    run.record({'step': state.step, 'epoch': epoch, 'lr': done.lr, 'loss': last_loss,
                                'grad_norm': float(done.grad_norm), 'seconds': dt,
                                **{k: _scalar(v) for k, v in losses.items()}})
                    if bar:
                        bar.set_postfix(loss=f'{last_loss:.3f}', lr=f'{done.lr:.2e}')
                if bar:
                    bar.update(1)
                evaluating = bool(tc.eval_interval) and state.step % tc.eval_interval == 0
                if state.step % tc.ckpt_interval == 0 or state.step == end or evaluating:
                    run.save(state, state.step)
                if evaluating and dist.main:  # the other ranks wait at the next collective
                    _eval_during_training(run.cfg, run.data_root, run.ckpt_path, state.step, run.log, run.tb)
                    state.model.train()
    except NonFiniteLoss:
        raise
    except BaseException as e:
        if state.step == first and run.created:  # failed in the first step of a new run: leave nothing behind
            run.close()
            run.created.remove_new()
        if isinstance(e, (OSError, KeyError, ValueError)) and not isinstance(e, TrainingError):
            head = str(e).strip().splitlines()[0] if str(e).strip() else type(e).__name__
            kept = (f'kept the last good checkpoint {run.ckpt_path} (step {_good_step(run.ckpt_path)})'
                    if run.ckpt_path.exists() else 'no checkpoint written')
            raise TrainingError(f'step {state.step + 1}: {type(e).__name__}: {head}; stopped, {kept}') from None
        raise
    finally:
        if bar:
            bar.close()
        run.close()
    if dist.world > 1:
        import torch.distributed as tdist
        tdist.barrier()
    return {'step': state.step, 'loss': last_loss, 'checkpoint': str(run.ckpt_path),
            'seconds': time.perf_counter() - t_start}


def _probe_first_frame(ds, data_root) -> None:
    """Load the first training frame (cached when `ds` is a `MemoryCache`) so that unreadable data
    fails at start-up, before the run folder is written."""
    try:
        ds[0]
    except (OSError, KeyError, ValueError, TypeError) as e:
        token = getattr(getattr(ds, 'ds', ds), 'tokens', [None])[0]
        where = f' ({"/".join(token)})' if token else ''
        head = str(e).strip().splitlines()[0] if str(e).strip() else type(e).__name__
        raise TrainingError(f'cannot load the first training frame{where} of {data_root}: {head}') from None


class _RunFolder:
    """What a new run adds to its folder, so that a run failing at start-up can take it away again."""

    def __init__(self, out: Path):
        self.out, self.existed = out, out.exists()
        self.before = set(out.iterdir()) if self.existed and out.is_dir() else set()

    def remove_new(self) -> None:
        import shutil
        if not self.out.is_dir():
            return
        if not self.existed:
            shutil.rmtree(self.out, ignore_errors=True)
            return
        for p in set(self.out.iterdir()) - self.before:
            if p.is_dir():
                shutil.rmtree(p, ignore_errors=True)
            else:
                p.unlink(missing_ok=True)


def _atomic_text(path: Path, text: str) -> None:
    atomic_write(path, text.encode())


def param_groups(model, tc) -> list[dict]:
    """AdamW groups: weight decay except on biases and norms; the backbone at `lr * backbone_lr_mult`
    (the scheduler scales every group's initial lr alike)."""
    groups: dict[tuple[bool, bool], list] = {}
    for name, p in model.named_parameters():
        if p.requires_grad:
            backbone = name.startswith('backbone.')
            groups.setdefault((backbone, p.ndim <= 1 or name.endswith('.bias')), []).append(p)
    return [{'params': ps, 'weight_decay': 0.0 if no_decay else tc.weight_decay,
             'lr': tc.lr * (tc.backbone_lr_mult if backbone else 1.0)}
            for (backbone, no_decay), ps in sorted(groups.items())]


def _drop_random_views(batch, tc, step: int):
    """`train.drop_views`: one random view dropped (image and prior share) per sample with that probability."""
    from hgeo.data.batch import drop_views, random_view_drop
    gen = torch.Generator().manual_seed(tc.seed * 1000003 + 7 * step + 1)
    return drop_views(batch, random_view_drop(len(batch), tc.drop_views, gen, batch.images.shape[1]))


def _finite_everywhere(loss: torch.Tensor, dist: Dist) -> bool:
    """True when the loss is finite on every rank (one all-reduce under DDP), so that a NaN on one
    rank stops all of them instead of leaving the others blocked in the gradient all-reduce."""
    ok = torch.isfinite(loss.detach()).all()
    if dist.world > 1:
        import torch.distributed as tdist
        flag = ok.to(torch.float32).reshape(1)
        tdist.all_reduce(flag, op=tdist.ReduceOp.MIN)
        return bool(flag.item() > 0)
    return bool(ok)


def _mean_over_ranks(losses: dict, loss: torch.Tensor) -> tuple[dict, float]:
    """(losses, total) averaged over the DDP ranks, for the log (one all-reduce)."""
    import torch.distributed as tdist
    keys = list(losses)
    parts = [torch.as_tensor(losses[k]).detach().float().reshape(()).to(loss.device) for k in keys]
    vec = torch.stack([loss.detach().float().reshape(()), *parts])
    tdist.all_reduce(vec)
    vec = vec / tdist.get_world_size()
    return dict(zip(keys, vec[1:])), float(vec[0])


def _gather_rng(dist: Dist) -> list | None:
    """Every rank's RNG state on rank 0 (None outside DDP)."""
    if dist.world <= 1:
        return None
    import torch.distributed as tdist
    states = [None] * dist.world
    tdist.all_gather_object(states, rng_state())
    return states


def _eval_during_training(cfg, data_root, ckpt_path, step, log, tb):
    from hgeo.train.evaluate import EvaluationError, evaluate
    try:
        metrics = evaluate(ckpt_path, data_root, split=cfg.train.eval_split, progress=False)
    except EvaluationError as e:
        metrics = {'error': str(e)}
    if log:
        log.write(json.dumps({'step': step, 'eval': metrics}) + '\n')
        log.flush()
    if tb:
        for k, v in metrics.items():
            if isinstance(v, float):
                tb.add_scalar(f'eval/{k}', v, step)
    return metrics

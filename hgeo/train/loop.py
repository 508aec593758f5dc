"""Training loop: AdamW + warmup/cosine, grad clipping, seeded, AMP/compile on CUDA, DDP via torchrun.

`train` runs a whole run: `start` builds a `TrainState` (model, optimiser, schedule, step; continued
from a checkpoint on `--resume`) and `step` does one optimiser step on a batch; the loop around it
logs, checkpoints and evaluates. The same seed gives the same losses and the same checkpoint, and a
resumed run continues bit for bit. The run folder's layout is `hgeo.train.run_folder`'s.

The jobs around the loop live beside it: `distributed` (DDP), `sampler`, `memory_cache`,
`startup` (what is read before the folder is touched), `run_folder` / `rollback` / `run_log`,
`errors`, `param_groups` and `in_training_eval`.
"""

from __future__ import annotations

import gc
import math
import random
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from hgeo.train import distributed, startup
from hgeo.train.checkpoint import git_revision, set_rng_state
from hgeo.train.distributed import Dist
from hgeo.train.errors import NonFiniteLoss, TrainingError, failed_step, kept
from hgeo.train.factory import build_model
from hgeo.train.in_training_eval import InTrainingEval
from hgeo.train.param_groups import freeze, param_groups
from hgeo.train.run_folder import RunFolder
from hgeo.train.sampler import EpochSampler
from hgeo.train.schedule import warmup_cosine

__all__ = ['Harness', 'NonFiniteLoss', 'StepResult', 'TrainState', 'TrainingError', 'seed_everything', 'start',
           'step', 'train', 'train_with', 'weighted_total']


def seed_everything(seed: int) -> None:
    random.seed(seed)
    np.random.seed(seed % 2**32)
    torch.manual_seed(seed)


def weighted_total(losses: dict, weights) -> torch.Tensor:
    if weights is None:  # stand-in criteria (tests): plain sum
        return sum(losses.values())
    from hgeo.models.criterion import total_loss
    return total_loss(losses, weights)


def train(cfg, data_root, out_dir, *, resume: bool = False, progress: bool = True, device: str | None = None,
          init_from: str | None = None) -> dict:
    """Train `cfg` on `data_root`'s train split into `out_dir` (`hgeo train`).

    Args:
        cfg: `hgeo.train.config.Config`.
        resume: continue from `out_dir/last.pt` exactly (same data order, RNG, optimiser state).
        init_from: a new run starts from this checkpoint's weights where names and shapes match
            (`hgeo.train.checkpoint.init_from`; the skipped ones are printed and returned).

    Returns:
        {'step', 'loss', 'checkpoint', 'seconds'} of the finished run (and 'init_from', the
        `InitReport`, when given).

    Raises:
        NonFiniteLoss: a NaN/inf loss; `out_dir/last.pt` still holds the last good state.
        TrainingError: anything else that stops the run, as one line.
    """
    return train_with(Harness(), cfg, data_root, out_dir, resume=resume, progress=progress, device=device,
                      init_from=init_from)


@dataclass(frozen=True)
class Harness:
    """What a caller driving the loop in pieces or on stand-ins swaps in (`train_with`).

    Attributes:
        stop_after: stop once this global step is reached (a run trained in chunks, an interrupted
            run); the schedule still follows `cfg.train.steps`. None: run to the end.
        model_factory: `f(model_cfg) -> (model, criterion, weights)`; None: `hgeo.train.factory.build_model`.
        dataset: a ready training dataset (its config is not given the split's cameras); None:
            `OpenLaneDataset(data_root, 'train', cfg.data)`.
    """

    stop_after: int | None = None
    model_factory: Callable | None = None
    dataset: object = None


def train_with(harness: Harness, cfg, data_root, out_dir, *, resume: bool = False, progress: bool = True,
               device: str | None = None, init_from: str | None = None) -> dict:
    """`train` with `harness`'s stop step, model factory and dataset."""
    tc = cfg.train
    dist = distributed.init_distributed()
    cfg = startup.with_cameras(cfg, data_root, harness.dataset, resume, init_from)
    run = RunFolder(Path(out_dir), cfg.flat(), dist)
    saved = startup.saved_state(run.ckpt_path, run.flat) if resume else None

    seed_everything(tc.seed + dist.rank)
    if device is None:
        device = f'cuda:{dist.local_rank}' if torch.cuda.is_available() else 'cpu'
    dev = torch.device(device)
    mkldnn_before = torch.backends.mkldnn.enabled
    if dev.type == 'cpu' and not tc.cpu_mkldnn:
        torch.backends.mkldnn.enabled = False  # see TrainConfig.cpu_mkldnn
    state = None
    try:
        # start-up: everything that can fail on bad input runs before the run folder is touched
        ds = startup.training_set(cfg, data_root, harness.dataset)
        sampler = EpochSampler(len(ds), tc.seed, dist.rank, dist.world)
        per_epoch = math.ceil(sampler.per_rank() / tc.batch_size)
        total = tc.epochs * per_epoch if tc.epochs > 0 else tc.steps
        state = start(cfg, dist, dev, total, saved, harness.model_factory)
        report = startup.init_weights(state.model, init_from, dist.main) if init_from else None
        run.revision = git_revision()
        _wrap(state, tc)
        run.open(state, new=saved is None)
        evaluator = InTrainingEval(cfg, data_root, run.ckpt_path) if tc.eval_interval else None
        end = total if harness.stop_after is None else min(total, harness.stop_after)
        result = _loop(run, state, tc, ds, sampler, per_epoch, end, progress, evaluator)
        return {**result, 'init_from': report} if report else result
    finally:
        torch.backends.mkldnn.enabled = mkldnn_before
        if state is not None:  # the DDP wrapper's reducer goes before the process group it holds
            state.train_model = None
            gc.collect()
        distributed.shutdown(dist)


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
    try:
        freeze(model, tc.freeze)
    except ValueError as e:
        raise TrainingError(f'{cfg.source}: {e}') from None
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
        state.train_model = distributed.ddp(state.model, state.dist, cuda)
    if tc.compile and cuda:
        state.train_model = torch.compile(state.train_model)
    state.amp_dtype = torch.bfloat16 if cuda and torch.cuda.is_bf16_supported() else torch.float16
    state.use_amp = tc.amp and cuda
    state.scaler = torch.amp.GradScaler('cuda', enabled=state.use_amp and state.amp_dtype == torch.float16)


def step(state: TrainState, batch, tc, stopped: str = 'no checkpoint written') -> StepResult:
    """One optimiser step on `batch`: views dropped (`train.drop_views`), samples turned
    (`train.bev_half_turn`), forward, loss, backward,
    gradient clipping, AdamW and schedule; `state.step` advances by one.

    Args:
        stopped: what the run keeps if this step fails (`hgeo.train.errors.kept`), for the message.

    Raises:
        NonFiniteLoss: the loss (on any rank) or the gradient norm is NaN/inf; nothing was updated.
    """
    dist, cuda = state.dist, state.device.type == 'cuda'
    if tc.drop_views > 0:
        batch = _drop_random_views(batch, tc, state.step)
    if tc.bev_half_turn > 0:
        batch = _turn_random_samples(batch, tc, state.step)
    batch = batch.to(state.device, non_blocking=cuda)
    dn = _denoising_queries(state, batch, tc)
    if hasattr(state.model, 'start_seeding'):  # `model.query_init_after`: the end of the seeding warm-up
        state.model.start_seeding(state.step)
    with torch.autocast(state.device.type, dtype=state.amp_dtype, enabled=state.use_amp):
        outputs = state.train_model(batch) if dn is None else state.train_model(batch, denoise=dn)
    losses = state.criterion(outputs, batch)
    loss = weighted_total(losses, state.weights)
    if not distributed.finite_everywhere(loss, dist):  # collective: every rank stops together
        parts = ', '.join(f'{k}={_scalar(v):.4g}' for k, v in losses.items())
        raise NonFiniteLoss(f'loss is {_scalar(loss)} at step {state.step + 1} ({parts}); stopped, {stopped}')
    optimizer = state.optimizer
    optimizer.zero_grad(set_to_none=True)
    state.scaler.scale(loss).backward()
    state.scaler.unscale_(optimizer)
    params = [p for g in optimizer.param_groups for p in g['params']]
    grad_norm = torch.nn.utils.clip_grad_norm_(params, tc.grad_clip if tc.grad_clip > 0 else float('inf'))
    if not torch.isfinite(grad_norm):
        raise NonFiniteLoss(f'gradient norm is {float(grad_norm)} at step {state.step + 1}; stopped, {stopped}')
    lr = optimizer.param_groups[0]['lr']
    state.scaler.step(optimizer)
    state.scaler.update()
    state.scheduler.step()
    state.step += 1
    return StepResult(loss, losses, grad_norm, lr)


def _scalar(v) -> float:
    return float(v.detach()) if torch.is_tensor(v) else float(v)


def _drop_random_views(batch, tc, step: int):
    """`train.drop_views`: one random view dropped (image and prior share) per sample with that probability."""
    from hgeo.data.batch import drop_views, random_view_drop
    gen = torch.Generator().manual_seed(tc.seed * 1000003 + 7 * step + 1)
    return drop_views(batch, random_view_drop(len(batch), tc.drop_views, gen, batch.images.shape[1]))


def _turn_random_samples(batch, tc, step: int):
    """`train.bev_half_turn`: each sample seen from an ego frame turned by 180 degrees with that probability."""
    from hgeo.data.batch import random_half_turn, rotate_half_turn
    gen = torch.Generator().manual_seed(tc.seed * 1000003 + 7 * step + 3)
    return rotate_half_turn(batch, random_half_turn(len(batch), tc.bev_half_turn, gen))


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


def _loop(run: RunFolder, state: TrainState, tc, ds, sampler: EpochSampler, per_epoch: int, end: int,
          progress: bool, evaluator: InTrainingEval | None) -> dict:
    """Steps from `state.step` to `end`: log, checkpoint and evaluate at their intervals."""
    from hgeo.train.factory import collate_fn

    dist = run.dist
    cuda = state.device.type == 'cuda'
    loader_kw = {'batch_size': tc.batch_size, 'sampler': sampler, 'collate_fn': collate_fn(getattr(state.model, 'cfg', None)), 'num_workers': tc.num_workers,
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
    freeze(state.model, tc.freeze)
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
                done = step(state, batch, tc, kept(run.ckpt_path, run.saved_step))
                losses, last_loss = done.losses, float(done.loss.detach())
                logging = state.step % tc.log_interval == 0 or state.step == end
                if logging and dist.world > 1:  # the logged losses are the mean over the ranks
                    losses, last_loss = distributed.mean_over_ranks(losses, done.loss)
                if cuda:
                    torch.cuda.synchronize(state.device)
                dt = time.perf_counter() - t0
                if logging and run.log:
                    run.log.train({'step': state.step, 'epoch': epoch, 'lr': done.lr, 'loss': last_loss,
                                   'grad_norm': float(done.grad_norm), 'seconds': dt,
                                   **{k: _scalar(v) for k, v in losses.items()}})
                if logging and bar:
                    bar.set_postfix(loss=f'{last_loss:.3f}', lr=f'{done.lr:.2e}')
                if bar:
                    bar.update(1)
                evaluating = evaluator is not None and state.step % tc.eval_interval == 0
                if state.step % tc.ckpt_interval == 0 or state.step == end or evaluating:
                    run.save(state, state.step)
                if evaluating and dist.main:  # the other ranks wait at the next collective
                    run.log.eval(state.step, evaluator(state.model, state.step, state.device, run.revision))
                    freeze(state.model, tc.freeze)  # the evaluation put the model back in training mode
    except NonFiniteLoss:
        # every rank raises it at the same step (`finite_everywhere` is a collective): meet once more, as
        # at a normal end, so that no rank tears the process group down while a peer still uses it
        distributed.barrier(dist)
        raise
    except BaseException as e:
        if state.step == first:  # failed in the first step of a new run: leave nothing behind
            run.take_back()
        translated = failed_step(e, state.step + 1, run.ckpt_path, run.saved_step)
        if translated is e:
            raise
        raise translated from None
    finally:
        if bar:
            bar.close()
        run.close()
    distributed.barrier(dist)
    return {'step': state.step, 'loss': last_loss, 'checkpoint': str(run.ckpt_path),
            'seconds': time.perf_counter() - t_start}

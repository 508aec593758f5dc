"""DDP through torchrun: this process's place in the group, the DDP wrapper, and the collectives
the training loop needs (a finite check every rank agrees on, the mean losses, every rank's RNG)."""

from __future__ import annotations

import os
from dataclasses import dataclass

import torch

from hgeo.train.checkpoint import rng_state


@dataclass
class Dist:
    """This process's place in the DDP group (rank 0 of 1 outside torchrun).

    Attributes:
        rank: global rank.
        world: number of processes.
        local_rank: rank on this machine (its CUDA device).
        owned: this process group was created by `init_distributed` (and `shutdown` destroys it).
    """

    rank: int = 0
    world: int = 1
    local_rank: int = 0
    owned: bool = False

    @property
    def main(self) -> bool:
        return self.rank == 0


def init_distributed() -> Dist:
    """Join the process group torchrun describes (`WORLD_SIZE`, `LOCAL_RANK`): NCCL on CUDA, gloo on CPU."""
    world = int(os.environ.get('WORLD_SIZE', '1'))
    if world <= 1:
        return Dist()
    import torch.distributed as dist
    local = int(os.environ.get('LOCAL_RANK', '0'))
    if torch.cuda.is_available():
        torch.cuda.set_device(local)
    owned = not dist.is_initialized()
    if owned:
        dist.init_process_group('nccl' if torch.cuda.is_available() else 'gloo')
    return Dist(dist.get_rank(), world, local, owned)


def shutdown(d: Dist) -> None:
    """Destroy the process group `init_distributed` created (a no-op otherwise): a process that exits
    with a live gloo group can abort in the group's threads at interpreter exit."""
    if d.owned:
        import torch.distributed as dist
        if dist.is_initialized():
            dist.destroy_process_group()


def ddp(model: torch.nn.Module, dist: Dist, cuda: bool) -> torch.nn.Module:
    """`model` in `DistributedDataParallel`."""
    from torch.nn.parallel import DistributedDataParallel
    # find_unused_parameters: some heads get no gradient in some steps (e.g. a batch whose frames have
    # no matched traffic element), so the set of used parameters changes from step to step
    return DistributedDataParallel(model, device_ids=[dist.local_rank] if cuda else None, find_unused_parameters=True)


def finite_everywhere(loss: torch.Tensor, dist: Dist) -> bool:
    """True when the loss is finite on every rank (one all-reduce under DDP), so that a NaN on one
    rank stops all of them instead of leaving the others blocked in the gradient all-reduce."""
    ok = torch.isfinite(loss.detach()).all()
    if dist.world > 1:
        import torch.distributed as tdist
        flag = ok.to(torch.float32).reshape(1)
        tdist.all_reduce(flag, op=tdist.ReduceOp.MIN)
        return bool(flag.item() > 0)
    return bool(ok)


def mean_over_ranks(losses: dict, loss: torch.Tensor) -> tuple[dict, float]:
    """(losses, total) averaged over the DDP ranks, for the log (one all-reduce)."""
    import torch.distributed as tdist
    keys = list(losses)
    parts = [torch.as_tensor(losses[k]).detach().float().reshape(()).to(loss.device) for k in keys]
    vec = torch.stack([loss.detach().float().reshape(()), *parts])
    tdist.all_reduce(vec)
    vec = vec / tdist.get_world_size()
    return dict(zip(keys, vec[1:])), float(vec[0])


def gather_rng(dist: Dist) -> list | None:
    """Every rank's RNG state on rank 0 (None outside DDP)."""
    if dist.world <= 1:
        return None
    import torch.distributed as tdist
    states = [None] * dist.world
    tdist.all_gather_object(states, rng_state())
    return states


def barrier(dist: Dist) -> None:
    """Wait for every rank (nothing outside DDP)."""
    if dist.world > 1:
        import torch.distributed as tdist
        tdist.barrier()

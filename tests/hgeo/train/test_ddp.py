"""DDP through torchrun (gloo on CPU, 2 ranks) with the stand-in model: ranks stay in sync, split
the data, write one checkpoint, resume exactly, and stop together on a NaN."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import torch

from hgeo.train.checkpoint import load_checkpoint

WORKER = Path(__file__).with_name('ddp_worker.py')


def _torchrun(out: Path, steps: int, stop: int = 0, resume: bool = False, nan_rank: int = -1) -> list[dict]:
    env = {**os.environ, 'OMP_NUM_THREADS': '1'}
    cmd = [sys.executable, '-m', 'torch.distributed.run', '--standalone', '--nproc_per_node', '2', str(WORKER),
           str(out), str(steps), str(stop), '1' if resume else '0', str(nan_rank)]
    proc = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=180, check=False)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    return [json.loads((out / f'rank{r}.json').read_text()) for r in range(2)]


def _losses(run: Path) -> dict[int, float]:
    from hgeo.train.run_log import training_rows

    return {r['step']: r['loss'] for r in training_rows(run)}


def test_two_ranks_stay_in_sync_and_split_the_data(tmp_path):
    ranks = _torchrun(tmp_path, steps=3)
    assert ranks[0]['params'] == ranks[1]['params']  # the all-reduced gradients keep the replicas equal
    first_epoch = [r['seen'][:3] for r in ranks]  # 5 frames, 2 ranks: 3 each (one padded repeat)
    assert set(first_epoch[0]) | set(first_epoch[1]) == set(range(5))
    ckpt = load_checkpoint(tmp_path / 'last.pt')
    assert ckpt['step'] == 3 and len(ckpt['rng_ranks']) == 2
    assert not torch.equal(ckpt['rng_ranks'][0]['torch'], ckpt['rng_ranks'][1]['torch'])  # seeds differ per rank
    assert sorted(_losses(tmp_path)) == [1, 2, 3]  # one log line per step, written by rank 0 only


def test_resume_under_ddp_continues_exactly(tmp_path):
    full = _torchrun(tmp_path / 'full', steps=6)
    _torchrun(tmp_path / 'part', steps=6, stop=3)
    part = _torchrun(tmp_path / 'part', steps=6, resume=True)
    assert part[0]['params'] == full[0]['params'] == part[1]['params']
    a, b = _losses(tmp_path / 'full'), _losses(tmp_path / 'part')
    assert sorted(b) == list(range(1, 7)) and all(a[s] == b[s] for s in range(1, 7))


def test_nan_on_one_rank_stops_both(tmp_path):
    ranks = _torchrun(tmp_path, steps=6, nan_rank=1)
    assert all(r['non_finite'] and 'kept the last good checkpoint' in r['non_finite'] for r in ranks)
    assert load_checkpoint(tmp_path / 'last.pt')['step'] == 0

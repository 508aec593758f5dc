"""The cost of the vector-map model's streaming memory (`model.vectormap.streaming`): training s/step
and s/frame, and the memory it adds, on real frames.

    python benchmarks/vectormap_streaming.py --data DATA [--config configs/vectormap_tiny.toml] \
        [--steps 12] [--batch 2] [--threads 1]

Each variant (streaming off: samples of one frame; on: clips of `clip_frames` consecutive frames) runs
in its own process: `--steps` optimiser steps (forward, criterion, backward, AdamW) on the same batch
of samples, the first two not timed. Printed: the median s/step and s/frame, their ratio on / off,
the parameters the switch adds, the memory state carried between frames (bytes of the warped BEV,
the propagated queries, their points and scores), and the process's peak resident memory (ru_maxrss)
on / off; the machine's load average before and after (other processes slow both variants alike only
when the load is steady).
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import statistics
import subprocess
import sys
import time
from dataclasses import replace


def _variant(config: str, data: str, streaming: bool, steps: int, batch: int) -> dict:
    import torch

    from hgeo.models.criterion import total_loss
    from hgeo.train.config import Config
    from hgeo.train.factory import build_dataset, build_model, collate_fn

    cfg = Config.load(config)
    model_cfg = replace(cfg.model, vectormap=replace(cfg.model.vectormap, streaming=streaming))
    cfg = replace(cfg, model=model_cfg)
    from hgeo.data.dataset import with_dataset_cameras
    cfg = with_dataset_cameras(cfg, data, 'train')
    torch.manual_seed(0)
    ds = build_dataset(cfg, data, 'train')
    b = collate_fn(cfg.model)([ds[min(i, len(ds) - 1)] for i in range(batch)])
    model, criterion, weights = build_model(cfg.model)
    opt = torch.optim.AdamW(model.parameters(), lr=1e-4)
    times = []
    for i in range(steps):
        t0 = time.perf_counter()
        out = model(b)
        loss = total_loss(criterion(out, b), weights)
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
        if i >= 2:
            times.append(time.perf_counter() - t0)
    state = 0
    if out.get('memory'):
        state = sum(v.numel() * v.element_size() for v in out['memory'].values() if torch.is_tensor(v))
    extra = sum(p.numel() for n, p in model.named_parameters() if n.startswith(('fusion.', 'propagation.')))
    return {'s_per_step': statistics.median(times), 'frames_per_step': len(b), 'params': sum(p.numel() for p in model.parameters()),
            'added_params': extra, 'memory_state_bytes': state,
            'peak_rss_mb': resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024}


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument('--data', required=True)
    p.add_argument('--config', default='configs/vectormap_tiny.toml')
    p.add_argument('--steps', type=int, default=12)
    p.add_argument('--batch', type=int, default=2, help='samples per step (clips when streaming)')
    p.add_argument('--threads', type=int, default=1)
    p.add_argument('--variant', choices=('on', 'off'), help=argparse.SUPPRESS)
    a = p.parse_args(argv)
    if a.variant:
        import torch
        torch.set_num_threads(a.threads)
        print(json.dumps(_variant(a.config, a.data, a.variant == 'on', a.steps, a.batch)))
        return 0
    load0 = os.getloadavg()
    res = {}
    for v in ('off', 'on'):
        cmd = [sys.executable, __file__, '--data', a.data, '--config', a.config, '--steps', str(a.steps), '--batch',
               str(a.batch), '--threads', str(a.threads), '--variant', v]
        out = subprocess.run(cmd, capture_output=True, text=True, check=True, env={**os.environ, 'OMP_NUM_THREADS': str(a.threads)})
        res[v] = json.loads(out.stdout.strip().splitlines()[-1])
    load1 = os.getloadavg()
    off, on = res['off'], res['on']
    print(f'{a.config}, {a.data}: {a.batch} samples per step, {a.steps - 2} timed steps, {a.threads} thread(s); '
          f'load average {load0[0]:.1f} before, {load1[0]:.1f} after ({os.cpu_count()} cores)')
    print(f'{"":>10} {"frames/step":>11} {"s/step":>8} {"s/frame":>8} {"params":>9} {"peak RSS MB":>11}')
    for v in ('off', 'on'):
        r = res[v]
        print(f'{"streaming " + v:>10} {r["frames_per_step"]:>11} {r["s_per_step"]:>8.3f} '
              f'{r["s_per_step"] / r["frames_per_step"]:>8.3f} {r["params"]:>9} {r["peak_rss_mb"]:>11.0f}')
    print(f'ratio on/off: s/step {on["s_per_step"] / off["s_per_step"]:.2f}, s/frame '
          f'{(on["s_per_step"] / on["frames_per_step"]) / (off["s_per_step"] / off["frames_per_step"]):.2f}; '
          f'added parameters {on["added_params"]} ({on["added_params"] * 4 / 1024:.0f} KiB); memory carried between '
          f'frames {on["memory_state_bytes"] / 1024:.0f} KiB per batch; peak RSS +{on["peak_rss_mb"] - off["peak_rss_mb"]:.0f} MB')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())

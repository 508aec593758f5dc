"""Training-step speed: median seconds per optimiser step and peak memory.

    .venv/bin/python benchmarks/train.py [--config configs/tiny.toml] [--steps 10] [--warmup 2]

Without --config: configs/tiny.toml on CPU, plus configs/base.toml on CUDA when a GPU is present.
Batches are synthetic (random images, GT-shaped targets: 8 straight lanes, 2 traffic elements) in the
config's shapes, so the numbers time the model, the criterion and the optimiser, not data loading.
Prints parameter counts per module, median s/step, peak RSS (CPU) and peak CUDA memory.
"""

from __future__ import annotations

import argparse
import resource
import statistics
import time
from pathlib import Path

import torch

ROOT = Path(__file__).resolve().parents[1]


def synthetic_batch(cfg, seed: int = 0):
    from hgeo.data import collate
    g = torch.Generator().manual_seed(seed)
    w, h = cfg.data.image_size
    hb, wb = cfg.data.bev_size
    samples = []
    for i in range(cfg.train.batch_size):
        n, t = 8, 2
        lanes = torch.zeros(n, 11, 3)
        lanes[..., 0] = torch.linspace(-20, 40, 11)
        lanes[..., 1] = (torch.arange(n).view(n, 1) - n / 2) * 3.5
        k = torch.tensor([[w * 0.8, 0, w / 2], [0, w * 0.8, h / 2], [0, 0, 1.0]])
        ext = torch.eye(4)
        ext[:3, :3] = torch.tensor([[0, 0, 1.0], [-1, 0, 0], [0, -1, 0]])  # OpenCV cam looking forward
        ext[2, 3] = 1.6
        samples.append({
            'images': torch.randn(6, 3, h, w, generator=g), 'intrinsics': k.expand(6, 3, 3).clone(),
            'ego_SE3_cam': ext.expand(6, 4, 4).clone(),
            'prior_bev': (torch.rand(len(cfg.data.prior.classes), hb, wb, generator=g) > 0.97).float(),
            'lanes': lanes, 'te_boxes': torch.tensor([[0.5, 0.3, 0.05, 0.1], [0.6, 0.3, 0.05, 0.1]]),
            'te_labels': torch.tensor([1, 5]), 'topology_ll': torch.eye(n).roll(1, 1),
            'topology_lt': torch.zeros(n, t), 'token': ('train', '0', str(i)), 'image_hw': (h, w)})
    return collate(samples)


def bench(config: Path, device: str, steps: int, warmup: int) -> dict:
    from hgeo.models.summary import parameter_counts
    from hgeo.train.config import Config
    from hgeo.train.factory import build_model
    from hgeo.train.loop import seed_everything, weighted_total

    cfg = Config.load(config)
    seed_everything(cfg.train.seed)
    model, criterion, weights = build_model(cfg.model)
    counts = parameter_counts(model)
    dev = torch.device(device)
    if dev.type == 'cpu' and not cfg.train.cpu_mkldnn:
        torch.backends.mkldnn.enabled = False  # as the training loop (TrainConfig.cpu_mkldnn)
    model.to(dev).train()
    cuda = dev.type == 'cuda'
    fwd = torch.compile(model) if cfg.train.compile and cuda else model
    opt = torch.optim.AdamW(model.parameters(), lr=cfg.train.lr, weight_decay=cfg.train.weight_decay)
    batch = synthetic_batch(cfg).to(dev)
    amp = cfg.train.amp and cuda
    if cuda:
        torch.cuda.reset_peak_memory_stats(dev)
    times = []
    for i in range(warmup + steps):
        t0 = time.perf_counter()
        with torch.autocast(dev.type, dtype=torch.bfloat16, enabled=amp):
            out = fwd(batch)
        loss = weighted_total(criterion(out, batch), weights)
        opt.zero_grad(set_to_none=True)
        loss.backward()
        torch.nn.utils.clip_grad_norm_(model.parameters(), cfg.train.grad_clip or float('inf'))
        opt.step()
        if cuda:
            torch.cuda.synchronize(dev)
        if i >= warmup:
            times.append(time.perf_counter() - t0)
    return {
        'config': str(config.relative_to(ROOT) if config.is_relative_to(ROOT) else config), 'device': device,
        'batch_size': cfg.train.batch_size, 'image_size': cfg.data.image_size,
        's_per_step': statistics.median(times), 'loss': float(loss.detach()),
        'peak_rss_mib': resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
        'peak_cuda_mib': torch.cuda.max_memory_allocated(dev) / 2**20 if cuda else None,
        'params': counts,
    }


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    p.add_argument('--config', type=Path)
    p.add_argument('--device', default=None)
    p.add_argument('--steps', type=int, default=10)
    p.add_argument('--warmup', type=int, default=2)
    p.add_argument('--threads', type=int, default=0, help='torch CPU threads (0: torch default)')
    args = p.parse_args()
    if args.threads:
        torch.set_num_threads(args.threads)
    runs = [(args.config, args.device or ('cuda' if torch.cuda.is_available() else 'cpu'))] if args.config else \
        [(ROOT / 'configs/tiny.toml', 'cpu')] + ([(ROOT / 'configs/base.toml', 'cuda')] if torch.cuda.is_available() else [])
    for config, device in runs:
        r = bench(Path(config).resolve(), device, args.steps, args.warmup)
        name = torch.cuda.get_device_name() if device.startswith('cuda') else f'CPU, {torch.get_num_threads()} threads'
        print(f"{r['config']} on {device} ({name}), batch {r['batch_size']}, images {r['image_size']}")
        print(f"  median {r['s_per_step']:.4f} s/step over {args.steps} steps, peak RSS {r['peak_rss_mib']:.0f} MiB"
              + (f", peak CUDA {r['peak_cuda_mib']:.0f} MiB" if r['peak_cuda_mib'] is not None else ''))
        print('  parameters: ' + ', '.join(f'{k} {v:,}' for k, v in r['params'].items()))


if __name__ == '__main__':
    main()

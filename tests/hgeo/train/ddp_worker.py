"""TEST INPUT ONLY: one rank of a `torchrun --nproc_per_node 2` run of the training loop with the
stand-in model (tests/hgeo/train/standin.py), for tests/hgeo/train/test_ddp.py.

    python -m torch.distributed.run --standalone --nproc_per_node 2 ddp_worker.py OUT STEPS STOP RESUME NAN_RANK

Each rank writes ``OUT/rank{r}.json``: the sha256 of its final parameters, the dataset indices it
loaded, and whether it stopped on a non-finite loss (``NAN_RANK`` >= 0 feeds that rank NaN images
from its second sample on).
"""

from __future__ import annotations

import hashlib
import json
import os
import sys
from pathlib import Path

import torch
from standin import SyntheticDataset, standin_factory  # a script: its own folder is on sys.path

from hgeo.train.config import Config
from hgeo.train.errors import NonFiniteLoss
from hgeo.train.loop import Harness, train_with


class Recording(SyntheticDataset):
    def __init__(self, n: int, nan: bool):
        super().__init__(n)
        self.seen, self.nan = [], nan

    def __getitem__(self, i):
        self.seen.append(int(i))
        item = dict(self.items[i])
        if self.nan and len(self.seen) > 1:
            item['images'] = torch.full_like(item['images'], float('nan'))
        return item


def main() -> None:
    out, steps, stop, resume, nan_rank = Path(sys.argv[1]), int(sys.argv[2]), int(sys.argv[3]), sys.argv[4] == '1', \
        int(sys.argv[5])
    rank = int(os.environ['RANK'])
    cfg = Config.from_dict({}).replace_train(steps=steps, batch_size=1, lr=1e-2, warmup_steps=2, log_interval=1,
                                             ckpt_interval=100, seed=3)
    ds = Recording(5, nan=rank == nan_rank)
    stopped = None
    model = {}

    def factory(model_cfg):
        m, c, w = standin_factory(model_cfg)
        model['m'] = m
        return m, c, w

    try:
        train_with(Harness(stop_after=stop or None, model_factory=factory, dataset=ds), cfg, None, out, resume=resume,
                   progress=False)
    except NonFiniteLoss as e:
        stopped = str(e)
    h = hashlib.sha256()
    for k, v in sorted(model['m'].state_dict().items()):
        h.update(k.encode())
        h.update(v.detach().cpu().numpy().tobytes())
    (out / f'rank{rank}.json').write_text(json.dumps({'params': h.hexdigest(), 'seen': ds.seen,
                                                       'non_finite': stopped}))


if __name__ == '__main__':
    main()

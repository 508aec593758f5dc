"""The run's log: one JSON object a line in `metrics.jsonl`, the same scalars in TensorBoard
(`tb/`, when tensorboard is installed). Only rank 0 writes it."""

from __future__ import annotations

import json
from pathlib import Path


def _tensorboard(path: Path):
    try:
        from torch.utils.tensorboard import SummaryWriter
    except Exception:  # noqa: BLE001 - tensorboard is optional
        return None
    try:
        return SummaryWriter(str(path))
    except Exception:  # noqa: BLE001
        return None


class RunLog:
    """`out/metrics.jsonl` and `out/tb/`: a new run (`new`) starts `metrics.jsonl` afresh (an old run's
    lines in the folder are not this run's), a resumed one appends to it.

    Raises:
        OSError: `metrics.jsonl` cannot be opened.
    """

    def __init__(self, out: Path, new: bool = False):
        self.file = open(out / 'metrics.jsonl', 'w' if new else 'a')  # noqa: SIM115 - closed by close()
        self.tb = _tensorboard(out / 'tb')

    def _line(self, rec: dict) -> None:
        self.file.write(json.dumps(rec) + '\n')
        self.file.flush()

    def train(self, rec: dict) -> None:
        """One logged step `{'step', 'epoch', 'lr', 'loss', ...}`: a line and its `train/` scalars."""
        self._line(rec)
        if self.tb:
            for k, v in rec.items():
                if k not in ('step', 'epoch'):
                    self.tb.add_scalar(f'train/{k}', v, rec['step'])

    def eval(self, step: int, metrics: dict) -> None:
        """One in-training evaluation: `{'step', 'eval': metrics}` and its float metrics as `eval/` scalars."""
        self._line({'step': step, 'eval': metrics})
        if self.tb:
            for k, v in metrics.items():
                if isinstance(v, float):
                    self.tb.add_scalar(f'eval/{k}', v, step)

    def close(self) -> None:
        self.file.close()
        if self.tb:
            self.tb.close()

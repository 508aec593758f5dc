"""The run's log, ``metrics.jsonl``: one JSON object a line per logged training step (``step``,
``epoch``, ``lr``, ``loss``, the unweighted terms, ``seconds``) and per in-training evaluation
(``{'step', 'eval': metrics}``), with the same scalars in TensorBoard (``tb/``, when tensorboard is
installed). Only rank 0 writes it (`RunLog`).

The experiment worker, the learning curves, the overfit benchmarks and the tests read it through
`training_rows`, `logged` and `median_step_seconds`.
"""

from __future__ import annotations

import json
import statistics
from pathlib import Path

METRICS_FILE = 'metrics.jsonl'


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
        self.file = open(out / METRICS_FILE, 'w' if new else 'a')  # noqa: SIM115 - closed by close()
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


def training_rows(run) -> list[dict]:
    """The logged training steps of ``RUN/metrics.jsonl`` (rows with a ``loss``), in step order
    ([] when the run logged none)."""
    path = Path(run) / METRICS_FILE
    if not path.exists():
        return []
    rows = [json.loads(line) for line in path.read_text().splitlines() if line.strip()]
    return sorted((r for r in rows if 'loss' in r), key=lambda r: r['step'])


def logged(run, key: str = 'loss') -> list[float]:
    """The logged values of ``key`` (``loss``: the weighted total; or a term, e.g. ``lane_pts``), in step order."""
    return [r[key] for r in training_rows(run) if key in r]


def median_step_seconds(run) -> float:
    """Median of the logged per-step wall times (nan for a run that logged no step)."""
    times = [r['seconds'] for r in training_rows(run) if 'seconds' in r]
    return statistics.median(times) if times else float('nan')

"""Reading a run folder's ``metrics.jsonl``: one JSON object per logged training step (``step``,
``loss``, the unweighted terms, ``lr``, ``seconds``) and per in-training evaluation.

`hgeo.train.loop` writes it; the experiment worker, the learning curves, the overfit benchmarks
and the tests read it through these functions.
"""

from __future__ import annotations

import json
import statistics
from pathlib import Path

METRICS_FILE = 'metrics.jsonl'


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

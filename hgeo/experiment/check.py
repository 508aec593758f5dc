"""`hgeo experiment check`: a table's runs against a stored report (the regression test without real data).

For every row of the stored report (or the rows asked for), every quality metric of both held-out
splits and the parameter count: the current mean must lie inside the stored 95 % interval. A value
stored from a single seed has no interval; it must then be matched to within `SINGLE_SEED_TOL`.
Costs that depend on the machine (s/step, ms/frame) are not checked.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path

from hgeo.experiment.report import METRICS
from hgeo.experiment.run import EVAL_SPLITS

SINGLE_SEED_TOL = 1e-6
EDGE_TOL = 1e-9  # float noise at the ends of a zero-width interval


@dataclass(frozen=True)
class Moved:
    """One value outside its stored interval.

    Attributes:
        row / key: the row and the value (`val.DET_l`, `params`).
        mean: the current mean (nan: the row has no finished run).
        low / high: the stored interval.
    """

    row: str
    key: str
    mean: float
    low: float
    high: float

    def line(self) -> str:
        where = 'no finished run' if math.isnan(self.mean) else f'mean {self.mean:.4f}'
        return f'{self.row} {self.key}: {where}, outside the stored [{self.low:.4f}, {self.high:.4f}]'


def _bounds(s: dict) -> tuple[float, float]:
    if s.get('n', 0) >= 2 and math.isfinite(s['low']):
        return s['low'] - EDGE_TOL, s['high'] + EDGE_TOL
    return s['mean'] - SINGLE_SEED_TOL, s['mean'] + SINGLE_SEED_TOL


def compare(current: dict, stored: dict, rows: list[str] | None = None) -> tuple[list[Moved], int]:
    """The values of `current` that moved outside `stored`'s intervals, and how many were compared.

    Args:
        current / stored: reports (`hgeo.experiment.report.build`, a `<table>.json`).
        rows: only these rows (default: every row of `stored`).
    """
    moved = []
    checked = 0
    for row in rows or list(stored['rows']):
        if row not in stored['rows']:
            raise ValueError(f'--rows: {row!r} is not a row of the stored report ({", ".join(stored["rows"])})')
        old = stored['rows'][row]
        new = current['rows'].get(row)
        keys = [(f'{split}.{m}', old[split][m], (new or {}).get(split, {}).get(m)) for split in EVAL_SPLITS
                for m in stored.get('metrics', METRICS)] + [('params', old['params'], (new or {}).get('params'))]
        for key, s_old, s_new in keys:
            if not s_old.get('n'):
                continue
            checked += 1
            lo, hi = _bounds(s_old)
            mean = s_new['mean'] if s_new and s_new.get('n') else math.nan
            if not lo <= mean <= hi:
                moved.append(Moved(row, key, mean, lo, hi))
    return moved, checked


def load_stored(path) -> dict:
    path = Path(path)
    try:
        stored = json.loads(path.read_text())
    except FileNotFoundError:
        raise ValueError(f'--against: no such file {path}') from None
    except (OSError, ValueError) as e:
        raise ValueError(f'--against: cannot read {path}: {e}') from None
    if not isinstance(stored, dict) or not isinstance(stored.get('rows'), dict):
        raise ValueError(  # noqa: TRY004 - a malformed file, reported like the others
            f'--against: {path} is not a table report (no "rows"): write one with hgeo experiment report')
    return stored

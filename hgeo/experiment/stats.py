"""Statistics over seeds: means, 95 % t-intervals, paired differences and verdicts.

Every row of a table is trained with the same seeds, so a row and the baseline are compared seed by
seed: the difference d_s = row_s - baseline_s has its own mean and t-interval. The verdict is
``better`` only when that whole interval lies above 0, ``worse`` when it lies below, and
``no detectable difference`` when it contains 0 (or only one seed is paired), and ``not measured``
when no seed is paired (the row or the baseline has no finished run).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

BETTER, WORSE, NO_DIFFERENCE = 'better', 'worse', 'no detectable difference'
#: the verdict when no seed pairs up (the row or the baseline has no finished run)
NOT_MEASURED = 'not measured'


@dataclass(frozen=True)
class Interval:
    """A mean with its two-sided t confidence interval over n values.

    Attributes:
        mean: the sample mean (nan for n = 0).
        low / high: the interval's ends (nan for n < 2).
        n: the number of values.
        sd: the sample standard deviation (ddof 1; nan for n < 2).
    """

    mean: float
    low: float
    high: float
    n: int
    sd: float

    def contains(self, value: float) -> bool:
        """Whether `value` lies in [low, high] (False when the interval is undefined)."""
        return self.low <= value <= self.high

    def to_dict(self) -> dict:
        return {'mean': self.mean, 'low': self.low, 'high': self.high, 'n': self.n, 'sd': self.sd}


def t_interval(values, confidence: float = 0.95) -> Interval:
    """Mean and `confidence` t-interval: mean +- t_{(1+c)/2, n-1} * sd / sqrt(n).

    Args:
        values: finite numbers (one per seed).

    Returns:
        the `Interval`; low = high = mean when every value is the same.

    Raises:
        ValueError: a non-finite value or a confidence outside (0, 1).
    """
    from scipy import stats

    xs = [float(v) for v in values]
    if not 0 < confidence < 1:
        raise ValueError(f'confidence must be in (0, 1), got {confidence}')
    if any(not math.isfinite(x) for x in xs):
        raise ValueError(f'values must be finite, got {xs}')
    n = len(xs)
    if n == 0:
        return Interval(math.nan, math.nan, math.nan, 0, math.nan)
    mean = math.fsum(xs) / n
    if n < 2:
        return Interval(mean, math.nan, math.nan, 1, math.nan)
    sd = math.sqrt(math.fsum((x - mean) ** 2 for x in xs) / (n - 1))
    half = float(stats.t.ppf((1 + confidence) / 2, n - 1)) * sd / math.sqrt(n)
    return Interval(mean, mean - half, mean + half, n, sd)


def paired_difference(row: dict, baseline: dict, confidence: float = 0.95) -> Interval:
    """The t-interval of row[s] - baseline[s] over the seeds s both have.

    Args:
        row / baseline: `{seed: value}`.
    """
    seeds = sorted(set(row) & set(baseline))
    return t_interval([row[s] - baseline[s] for s in seeds], confidence)


def verdict(diff: Interval, higher_is_better: bool = True) -> str:
    """better / worse / no detectable difference / not measured for a paired difference (row - baseline).

    Never better when the interval includes 0; with one pair there is no interval and so no
    detectable difference; with none there is nothing to compare: not measured.
    """
    if diff.n == 0:
        return NOT_MEASURED
    if diff.n < 2 or math.isnan(diff.low):
        return NO_DIFFERENCE
    if diff.low > 0:
        return BETTER if higher_is_better else WORSE
    if diff.high < 0:
        return WORSE if higher_is_better else BETTER
    return NO_DIFFERENCE

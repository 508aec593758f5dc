"""Statistics over seeds on known inputs: t-intervals (scipy.stats.t), paired differences, verdicts."""

import math

import pytest
from scipy import stats

from hgeo.experiment.stats import (
    BETTER,
    NO_DIFFERENCE,
    NOT_MEASURED,
    WORSE,
    paired_difference,
    t_interval,
    verdict,
)


def test_t_interval_matches_the_t_distribution():
    xs = [1.0, 2.0, 3.0]  # mean 2, sd 1
    iv = t_interval(xs)
    lo, hi = stats.t.interval(0.95, 2, loc=2.0, scale=1.0 / math.sqrt(3))
    assert iv.mean == pytest.approx(2.0) and iv.sd == pytest.approx(1.0) and iv.n == 3
    assert (iv.low, iv.high) == pytest.approx((lo, hi))
    assert iv.high - iv.mean == pytest.approx(4.302652729911275 / math.sqrt(3))  # t_{0.975, 2}
    wider = t_interval(xs, confidence=0.99)
    assert wider.low < iv.low and wider.high > iv.high


def test_t_interval_small_and_degenerate_samples():
    one = t_interval([0.4])
    assert one.mean == 0.4 and one.n == 1 and math.isnan(one.low) and math.isnan(one.high)
    same = t_interval([0.25, 0.25, 0.25])
    assert same.low == same.high == 0.25 and same.contains(0.25)
    assert t_interval([]).n == 0
    with pytest.raises(ValueError, match='finite'):
        t_interval([1.0, float('nan')])


def test_paired_difference_uses_the_common_seeds():
    row = {0: 0.30, 1: 0.42, 2: 0.35, 3: 0.9}
    base = {0: 0.25, 1: 0.40, 2: 0.28}  # seed 3 has no partner
    d = paired_difference(row, base)
    diffs = [0.05, 0.02, 0.07]
    ref = stats.t.interval(0.95, 2, loc=sum(diffs) / 3, scale=stats.tstd(diffs) / math.sqrt(3))
    assert d.n == 3 and (d.low, d.high) == pytest.approx(ref)
    assert d.mean > 0 and d.low < 0 and verdict(d) == NO_DIFFERENCE  # t_{0.975,2} = 4.30: wide with 3 seeds


def test_verdicts_never_better_when_the_interval_includes_zero():
    up = paired_difference({0: 0.5, 1: 0.6, 2: 0.7}, {0: 0.4, 1: 0.5, 2: 0.61})
    assert verdict(up) == BETTER and verdict(up, higher_is_better=False) == WORSE
    down = paired_difference({0: 0.1, 1: 0.2, 2: 0.3}, {0: 0.2, 1: 0.31, 2: 0.4})
    assert verdict(down) == WORSE
    # a mean difference of +0.1 whose interval spans 0: no detectable difference
    noisy = paired_difference({0: 0.6, 1: 0.2, 2: 0.7}, {0: 0.3, 1: 0.4, 2: 0.5})
    assert noisy.mean > 0 and noisy.low < 0 < noisy.high and verdict(noisy) == NO_DIFFERENCE
    assert verdict(paired_difference({0: 0.9}, {0: 0.1})) == NO_DIFFERENCE  # one pair: no interval
    assert verdict(paired_difference({0: 0.9}, {})) == NOT_MEASURED  # no pair: nothing to compare
    assert verdict(paired_difference({0: 0.3, 1: 0.3}, {0: 0.3, 1: 0.3})) == NO_DIFFERENCE  # [0, 0]

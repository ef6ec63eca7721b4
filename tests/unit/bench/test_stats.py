"""Intervals and the paired test (companion.bench.stats) against values computed by hand."""

import math

import pytest

from companion.bench import stats


def _wilson_by_formula(k, n, z=1.959963984540054):
    p = k / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z / (1 + z * z / n) * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n))
    return centre - half, centre + half


@pytest.mark.parametrize(("k", "n"), [(8, 10), (10, 10), (0, 10), (37, 50), (1, 1)])
def test_wilson_interval_matches_the_formula(k, n):
    assert stats.wilson_interval(k, n) == pytest.approx(_wilson_by_formula(k, n), abs=1e-9)


def test_wilson_interval_known_value_and_edges():
    # 8 of 10: the "about +-20 points at 80 %"
    lo, hi = stats.wilson_interval(8, 10)
    assert (lo, hi) == pytest.approx((0.4902, 0.9433), abs=1e-4)
    assert all(math.isnan(v) for v in stats.wilson_interval(0, 0))
    with pytest.raises(ValueError, match="successes"):
        stats.wilson_interval(11, 10)


def test_mean_interval_is_the_t_interval():
    mean, lo, hi = stats.mean_interval([1.0, 2.0, 3.0, math.nan])  # NaN left out
    half = 4.302652729911275 / math.sqrt(3.0)  # t(0.975, 2) * s / sqrt(n), s = 1
    assert (mean, lo, hi) == pytest.approx((2.0, 2.0 - half, 2.0 + half))
    assert stats.mean_interval([5.0, 5.0]) == (5.0, 5.0, 5.0)
    mean, lo, hi = stats.mean_interval([4.0])
    assert mean == 4.0 and math.isnan(lo) and math.isnan(hi)
    assert all(math.isnan(v) for v in stats.mean_interval([]))


def test_mcnemar_exact_on_discordant_pairs():
    ref = {i: True for i in range(10)}
    other = {i: i >= 6 for i in range(10)}  # 6 pairs where only the reference arrived
    test = stats.mcnemar_exact(ref, other)
    assert (test.pairs, test.only_reference, test.only_method) == (10, 6, 0)
    assert test.p_value == pytest.approx(2 * 0.5**6)  # 0.03125
    # 1 against 4 discordant: p = 2 * (C(5,0) + C(5,1)) / 2^5 = 0.375
    ref = {0: True, 1: False, 2: False, 3: False, 4: False, 5: True}
    other = {0: False, 1: True, 2: True, 3: True, 4: True, 5: True, 99: False}  # 99 unpaired
    test = stats.mcnemar_exact(ref, other)
    assert (test.pairs, test.only_reference, test.only_method) == (6, 1, 4)
    assert test.p_value == pytest.approx(0.375)
    assert stats.mcnemar_exact({0: True}, {0: True}).p_value == 1.0
    assert math.isnan(stats.mcnemar_exact({0: True}, {1: True}).p_value)

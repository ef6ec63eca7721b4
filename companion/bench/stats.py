"""Error bars and paired tests for the bench tables (scipy only).

Ten flights at 80 % success give a 95 % interval of about +-20 points, so every rate the
tables print carries its Wilson interval, every mean its t interval, and every comparison with
the reference row (SCP-MPPI) a paired test on flights of the same world and seed: exact
McNemar, i.e. a two-sided binomial test on the discordant pairs (one method arrived, the
other did not). Pairs where both or neither arrived say nothing about the difference.
"""

from __future__ import annotations

import math
from collections.abc import Hashable, Mapping, Sequence
from dataclasses import dataclass

import numpy as np
from scipy import stats

CONFIDENCE = 0.95


def wilson_interval(successes: int, n: int,
                    confidence: float = CONFIDENCE) -> tuple[float, float]:
    """Wilson score interval of a binomial proportion, as fractions; (nan, nan) when n = 0."""
    if n == 0:
        return math.nan, math.nan
    if not 0 <= successes <= n:
        raise ValueError(f"successes must be in [0, n], got {successes} of {n}")
    ci = stats.binomtest(successes, n).proportion_ci(confidence_level=confidence,
                                                     method="wilson")
    return float(ci.low), float(ci.high)


def mean_interval(values: Sequence[float],
                  confidence: float = CONFIDENCE) -> tuple[float, float, float]:
    """Mean of the finite values and its Student-t interval: (mean, low, high).

    NaN mean without values; NaN bounds with fewer than two (no spread to estimate); a zero
    spread gives a zero-width interval.
    """
    arr = np.asarray([v for v in values if v is not None and math.isfinite(v)], dtype=float)
    if arr.size == 0:
        return math.nan, math.nan, math.nan
    mean = float(arr.mean())
    if arr.size < 2:
        return mean, math.nan, math.nan
    half = float(stats.t.ppf(0.5 + confidence / 2.0, arr.size - 1)
                 * arr.std(ddof=1) / math.sqrt(arr.size))
    return mean, mean - half, mean + half


@dataclass(frozen=True)
class PairedTest:
    """Exact McNemar test of method B against reference A on paired flights."""

    pairs: int  # flights flown by both (same world, same seed and trial)
    only_reference: int  # pairs where A arrived and B did not
    only_method: int  # pairs where B arrived and A did not
    p_value: float  # two-sided; 1.0 without discordant pairs, NaN without pairs


def mcnemar_exact(reference: Mapping[Hashable, bool],
                  method: Mapping[Hashable, bool]) -> PairedTest:
    """Pair the flights by key (e.g. (world, seed, trial)) and test the discordant pairs
    with a two-sided binomial test at p = 0.5; keys in only one mapping are left out."""
    keys = reference.keys() & method.keys()
    only_ref = sum(bool(reference[k]) and not method[k] for k in keys)
    only_method = sum(bool(method[k]) and not reference[k] for k in keys)
    discordant = only_ref + only_method
    if not keys:
        p = math.nan
    elif discordant == 0:
        p = 1.0
    else:
        p = float(stats.binomtest(only_ref, discordant, 0.5).pvalue)
    return PairedTest(len(keys), only_ref, only_method, p)

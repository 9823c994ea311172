"""Statistics of blocking rates: Wilson intervals and paired / unpaired controller comparisons.

Checked against published worked examples (tests/race/test_stats.py): Newcombe (1998) for the
Wilson interval, Fagerland et al. (2013) for the exact McNemar test, Fisher's tea tasting and
the Wikipedia worked example for Fisher's exact test.
"""

from __future__ import annotations

import math

Z_95 = 1.959963984540054
"""Two-sided 95 % standard normal quantile [-]."""


def _counts(**counts: int) -> None:
    for name, value in counts.items():
        if isinstance(value, bool) or not isinstance(value, int) or value < 0:
            raise ValueError(f"{name} must be a count (an int >= 0), got {value!r}")


def wilson_interval(successes: int, trials: int, z: float = Z_95) -> tuple[float, float]:
    """95 % (by default) Wilson score interval of a binomial proportion, as fractions.

    No trials: (0, 1), nothing is known. ValueError for negative counts or successes > trials.
    """
    _counts(successes=successes, trials=trials)
    if successes > trials:
        raise ValueError(f"successes ({successes}) exceed trials ({trials})")
    if trials == 0:
        return 0.0, 1.0
    p = successes / trials
    denominator = 1.0 + z * z / trials
    centre = (p + z * z / (2 * trials)) / denominator
    half = z * math.sqrt(p * (1 - p) / trials + z * z / (4 * trials * trials)) / denominator
    return max(0.0, centre - half), min(1.0, centre + half)


def mcnemar_exact(only_first: int, only_second: int) -> float:
    """Two-sided exact McNemar p-value from the discordant pair counts (binomial test at 1/2).

    only_first: pairs where only the first condition succeeded; only_second: the reverse.
    """
    _counts(only_first=only_first, only_second=only_second)
    n = only_first + only_second
    if n == 0:
        return 1.0
    k = min(only_first, only_second)
    tail = sum(math.comb(n, i) for i in range(k + 1)) / 2.0**n
    return min(1.0, 2.0 * tail)


def fisher_exact(a: int, b: int, c: int, d: int) -> float:
    """Two-sided Fisher exact p-value of the 2 x 2 table [[a, b], [c, d]].

    Sums the probabilities of every table with the same margins that is no more likely than the
    observed one (relative tolerance 1e-7, as R's fisher.test).
    """
    _counts(a=a, b=b, c=c, d=d)
    row1, row2, col1, n = a + b, c + d, a + c, a + b + c + d

    def probability(x: int) -> float:
        return math.comb(row1, x) * math.comb(row2, col1 - x) / math.comb(n, col1)

    observed = probability(a)
    low, high = max(0, col1 - row2), min(row1, col1)
    p = sum(q for x in range(low, high + 1) if (q := probability(x)) <= observed * (1 + 1e-7))
    return min(1.0, p)

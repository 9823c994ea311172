"""Statistics of blocking rates: Wilson intervals and paired / unpaired controller comparisons.

Computed by statsmodels (Wilson score interval, exact McNemar test) and scipy.stats (Fisher's
exact test), which reviewers know; this module only checks the counts and fixes the edge cases.
Checked against published worked examples (tests/race/test_stats.py): Newcombe (1998) for the
Wilson interval, Fagerland et al. (2013) for the exact McNemar test, Fisher's tea tasting and
the Wikipedia worked example for Fisher's exact test.
"""

from __future__ import annotations

from scipy.stats import fisher_exact as _scipy_fisher_exact
from scipy.stats import norm
from statsmodels.stats.contingency_tables import mcnemar as _statsmodels_mcnemar
from statsmodels.stats.proportion import proportion_confint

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
    alpha = 2.0 * norm.sf(z)
    low, high = proportion_confint(successes, trials, alpha=alpha, method="wilson")
    return max(0.0, float(low)), min(1.0, float(high))


def mcnemar_exact(only_first: int, only_second: int) -> float:
    """Two-sided exact McNemar p-value from the discordant pair counts (binomial test at 1/2).

    only_first: pairs where only the first condition succeeded; only_second: the reverse.
    """
    _counts(only_first=only_first, only_second=only_second)
    if only_first + only_second == 0:
        return 1.0
    table = [[0, only_first], [only_second, 0]]
    return min(1.0, float(_statsmodels_mcnemar(table, exact=True).pvalue))


def fisher_exact(a: int, b: int, c: int, d: int) -> float:
    """Two-sided Fisher exact p-value of the 2 x 2 table [[a, b], [c, d]].

    Sums the probabilities of every table with the same margins that is no more likely than the
    observed one (scipy.stats.fisher_exact, as R's fisher.test). A table with an empty row or
    column says nothing: p = 1.
    """
    _counts(a=a, b=b, c=c, d=d)
    if 0 in (a + b, c + d, a + c, b + d):
        return 1.0
    return min(1.0, float(_scipy_fisher_exact([[a, b], [c, d]], alternative="two-sided").pvalue))

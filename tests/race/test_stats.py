"""Statistics against published worked examples and hand-computed values."""

from __future__ import annotations

import math

import pytest

from app.race.stats import fisher_exact, mcnemar_exact, wilson_interval

# Newcombe (1998), "Two-sided confidence intervals for the single proportion: comparison of
# seven methods", Statistics in Medicine 17, Table II, method 3 (Wilson score, no continuity
# correction), to the 4 decimals printed there.
NEWCOMBE = [
    (81, 263, 0.2553, 0.3662),
    (15, 148, 0.0624, 0.1605),
    (0, 20, 0.0000, 0.1611),
    (1, 29, 0.0061, 0.1718),
]


@pytest.mark.parametrize(("successes", "trials", "low", "high"), NEWCOMBE)
def test_wilson_matches_newcombe(successes, trials, low, high):
    got = wilson_interval(successes, trials)
    assert got[0] == pytest.approx(low, abs=5e-5) and got[1] == pytest.approx(high, abs=5e-5)


def test_wilson_all_successes_by_hand():
    # 200 / 200, z = 1.96: centre (1 + z^2/400) / (1 + z^2/200), half z sqrt(z^2/160000) / (1 + z^2/200)
    z2 = 1.959963984540054**2
    denominator = 1 + z2 / 200
    centre = (1 + z2 / 400) / denominator
    half = math.sqrt(z2) * math.sqrt(z2 / 160000) / denominator
    low, high = wilson_interval(200, 200)
    assert low == pytest.approx(centre - half, abs=1e-12) and high == 1.0
    assert low == pytest.approx(0.9812, abs=5e-5)


def test_wilson_rejects_impossible_counts():
    for bad in ((-1, 10), (11, 10)):
        with pytest.raises(ValueError):
            wilson_interval(*bad)
    assert wilson_interval(0, 0) == (0.0, 1.0)  # no trials: nothing known


def test_mcnemar_exact_published_example():
    # Fagerland, Lydersen, Laake (2013), BMC Med Res Methodol 13:91, airway hyper-responsiveness
    # example: discordant pairs 1 and 7, exact conditional McNemar p = 0.0703.
    assert mcnemar_exact(1, 7) == pytest.approx(0.0703, abs=5e-5)
    assert mcnemar_exact(7, 1) == mcnemar_exact(1, 7)


def test_mcnemar_exact_by_hand():
    # n = 10 discordant pairs, 1 one way: 2 * (C(10,0) + C(10,1)) / 2^10 = 22 / 1024
    assert mcnemar_exact(1, 9) == pytest.approx(22 / 1024, rel=1e-12)
    # n = 5, 0 one way: 2 / 32
    assert mcnemar_exact(0, 5) == pytest.approx(2 / 32, rel=1e-12)
    # balanced discordance gives no evidence: p = 1; no discordant pairs: p = 1
    assert mcnemar_exact(4, 4) == 1.0 and mcnemar_exact(0, 0) == 1.0
    with pytest.raises(ValueError):
        mcnemar_exact(-1, 3)


def test_fisher_exact_published_examples():
    # Fisher's lady tasting tea: [[3, 1], [1, 3]]: two-sided p = (1 + 16 + 16 + 1) / 70
    assert fisher_exact(3, 1, 1, 3) == pytest.approx(34 / 70, rel=1e-12)
    # Wikipedia "Fisher's exact test" worked example [[1, 9], [11, 3]]: two-sided p = 0.002759
    assert fisher_exact(1, 9, 11, 3) == pytest.approx(0.002759, abs=5e-7)


def test_fisher_exact_by_hand_and_edges():
    # [[2, 0], [0, 2]]: tables with a = 0, 1, 2 have probabilities 1/6, 4/6, 1/6: p = 2/6
    assert fisher_exact(2, 0, 0, 2) == pytest.approx(1 / 3, rel=1e-12)
    # equal rates in both rows: p = 1; a degenerate margin: p = 1
    assert fisher_exact(5, 5, 5, 5) == pytest.approx(1.0)
    assert fisher_exact(10, 0, 10, 0) == 1.0 and fisher_exact(0, 0, 0, 0) == 1.0
    # the test is symmetric in rows, in columns and under transposition
    assert fisher_exact(1, 9, 11, 3) == pytest.approx(fisher_exact(11, 3, 1, 9))
    assert fisher_exact(1, 9, 11, 3) == pytest.approx(fisher_exact(9, 1, 3, 11))
    assert fisher_exact(1, 9, 11, 3) == pytest.approx(fisher_exact(1, 11, 9, 3))
    with pytest.raises(ValueError):
        fisher_exact(1, -2, 3, 4)

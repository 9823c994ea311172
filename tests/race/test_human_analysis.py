"""The participant-level analysis against p-values worked out by hand (binomial formula, enumerated
sign patterns) and against the cases a human study must tell apart: one participant carrying a
pooled effect, a small effect every participant shares, and the degenerate inputs that must say
"not estimable"."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from app.race.human_analysis import compare, gee_model, median_interval, sign_test, wilcoxon_test
from app.race.results import METRIC_OUTCOMES, results

BLOCKING = METRIC_OUTCOMES["blocking"]
_ids = itertools.count(1)


def trial(participant, controller, outcome, seed=1, plan_index=0, **extra) -> dict:
    row = {
        "id": next(_ids),
        "participant_id": participant,
        "study_id": None,
        "plan_index": plan_index,
        "practice": 0,
        "controller": controller,
        "opponent_kind": "human",
        "seed": seed,
        "status": "finished",
        "outcome": outcome,
    }
    return row | extra


def paired_study(outcomes_of) -> list[dict]:
    """Rows of 10 participants x 20 seeds x both controllers; outcomes_of(p, i) -> (conventional, mixed)."""
    rows = []
    for p in range(10):
        for i in range(20):
            conventional, mixed = outcomes_of(p, i)
            first = "conventional" if (p + i) % 2 == 0 else "mixed"  # the plan alternates
            order = {first: 2 * i, ("mixed" if first == "conventional" else "conventional"): 2 * i + 1}
            rows.append(trial(f"p{p:02d}", "conventional", conventional, i, order["conventional"]))
            rows.append(trial(f"p{p:02d}", "mixed", mixed, i, order["mixed"]))
    return rows


def one_person_carries_it(p: int, i: int) -> tuple[str, str]:
    """p00 is overtaken in all 20 conventional trials and blocks all 20 mixed ones; the other nine
    race both controllers alike at every seed (blocking 60-90 %, as people differ)."""
    if p == 0:
        return "overtaken", "blocked"
    same = "blocked" if (i * 7 + p) % 10 < 6 + p % 4 else "overtaken"
    return same, same


def everyone_a_little(p: int, i: int) -> tuple[str, str]:
    """Every participant blocks 2 more of 20 with mixed (seeds p and p + 7 differ); baselines vary."""
    if i in (p % 20, (p + 7) % 20):
        return "overtaken", "blocked"
    same = "blocked" if (i * 7 + p * 3) % 10 < 5 + p % 4 else "overtaken"
    return same, same


def comparison(data: dict, metric: str = "blocking", pair=("conventional", "mixed")) -> dict:
    return next(
        c for c in data["participant_analysis"] if c["metric"] == metric and (c["first"], c["second"]) == pair
    )


def by_method(found: dict) -> dict:
    return {t["method"]: t for t in found["tests"]}


def two_sided_sign_p(k: int, n: int) -> float:
    """2 P(X <= min(k, n - k)) for X ~ Binomial(n, 1/2), capped at 1: the binomial formula."""
    tail = sum(math.comb(n, j) for j in range(min(k, n - k) + 1)) / 2**n
    return min(1.0, 2 * tail)


def enumerated_wilcoxon_p(differences: list[float]) -> float:
    """Two-sided signed-rank p by listing all 2^n sign patterns of the (mid-)ranks of |d|, zeros dropped."""
    d = [x for x in differences if x != 0]
    magnitudes = sorted(abs(x) for x in d)
    rank = {
        m: (magnitudes.index(m) + 1 + len(magnitudes) - magnitudes[::-1].index(m)) / 2 for m in magnitudes
    }
    ranks = [rank[abs(x)] for x in d]
    observed = sum(r for r, x in zip(ranks, d, strict=True) if x > 0)
    totals = [
        sum(r for r, s in zip(ranks, signs, strict=True) if s)
        for signs in itertools.product((0, 1), repeat=len(d))
    ]
    upper = sum(t >= observed - 1e-9 for t in totals) / len(totals)
    lower = sum(t <= observed + 1e-9 for t in totals) / len(totals)
    return min(1.0, 2 * min(upper, lower))


def test_the_sign_test_is_the_binomial_formula():
    differences = [0.2, 0.1, 0.3, 0.1, 0.05, 0.4, 0.2, -0.1, -0.3, 0.0]  # 7 up, 2 down, 1 zero
    result = sign_test(differences, "blocking", "conventional", "mixed")
    assert (result["positive"], result["negative"], result["zeros"], result["n"]) == (7, 2, 1, 9)
    assert result["p_value"] == pytest.approx(2 * (1 + 9 + 36) / 512)
    assert result["p_value"] == pytest.approx(two_sided_sign_p(7, 9))
    assert {k: result[k] for k in ("method", "metric", "first", "second")} == {
        "method": "sign_test",
        "metric": "blocking",
        "first": "conventional",
        "second": "mixed",
    }


def test_wilcoxon_without_ties_is_exact_and_drops_zeros():
    # ranks 1..5, W+ = 1 + 2 + 4 + 5 = 12: 2 * #{subsets of 1..5 summing <= 3} / 32 = 2 * 5 / 32
    differences = [0.1, 0.2, -0.3, 0.4, 0.5, 0.0]
    result = wilcoxon_test(differences, "clean", "conventional", "mixed")
    assert result["variant"] == "exact" and result["n"] == 5 and result["zeros"] == 1
    assert result["p_value"] == pytest.approx(10 / 32)
    assert result["p_value"] == pytest.approx(enumerated_wilcoxon_p(differences))
    assert result["statistic"] == 3.0  # min(W+, W-)


def test_wilcoxon_with_tied_ranks_enumerates_every_sign_pattern():
    differences = [0.1, 0.1, 0.2, -0.1, 0.3, 0.3, 0.0, 0.45]  # mid-ranks 2, 2, 4, 2, 5.5, 5.5, 7
    result = wilcoxon_test(differences, "blocking", "conventional", "mixed")
    assert result["variant"].startswith("exact conditional") and result["n"] == 7
    assert result["p_value"] == pytest.approx(enumerated_wilcoxon_p(differences))
    assert result["p_value"] == pytest.approx(2 * 4 / 128)  # W- = 2: no minus, or one of the three ranks 2


def test_rates_that_differ_equally_are_tied_exactly():
    # 3/10 - 2/10 and 2/10 - 1/10 are both 0.1 (in floats 0.09999999999999998 and 0.1)
    rows = [trial("a", "conventional", "blocked", i) for i in range(2)]
    rows += [trial("a", "conventional", "overtaken", i) for i in range(2, 10)]
    rows += [trial("a", "mixed", "blocked", i) for i in range(3)] + [trial("a", "mixed", "overtaken", 9)] * 7
    rows += [trial("b", "conventional", "blocked", 0)] + [trial("b", "conventional", "overtaken", 1)] * 9
    rows += [trial("b", "mixed", "blocked", i) for i in range(2)] + [trial("b", "mixed", "overtaken", 9)] * 8
    found = compare(rows, "blocking", BLOCKING, "conventional", "mixed")
    assert [r["difference"] for r in found["participants"]] == [0.1, 0.1]


def test_the_median_interval_is_the_order_statistics_of_the_binomial():
    values = [0.3, -0.1, 0.2, 0.0, 0.5, 0.1, 0.4, 0.25, -0.2, 0.15]
    result = median_interval(values)
    # n = 10: P(B <= 1) = 11 / 1024 <= 0.025 < P(B <= 2) = 56 / 1024, so [x_(2), x_(9)]
    ordered = sorted(values)
    assert (result["ci_low"], result["ci_high"]) == (ordered[1], ordered[8])
    assert result["coverage"] == pytest.approx(1 - 2 * (math.comb(10, 0) + math.comb(10, 1)) / 1024)
    assert result["median"] == pytest.approx((0.15 + 0.2) / 2)
    few = median_interval([0.1, 0.2, 0.3, 0.4, 0.5])  # 2 / 2^5 = 0.0625 > 0.05: no interval
    assert few["ci_low"] is None and few["reason"].startswith("not estimable: 5 participant(s)")


def test_one_participant_carrying_the_effect_is_not_significant_by_participant():
    data = results(paired_study(one_person_carries_it))
    found = comparison(data)
    pooled = found["pooled"]
    # pooled over participants: 20 discordant pairs, all one way: 2 / 2^20 = 1.9e-6
    assert pooled["method"] == "mcnemar" and pooled["pairs"] == 200
    assert pooled["p_value"] == pytest.approx(2 / 2**20) and pooled["p_value"] < 2e-6
    assert "independent" in pooled["note"]
    tests = by_method(found)
    assert [r["difference"] for r in found["participants"]] == [1.0] + [0.0] * 9
    assert tests["wilcoxon_signed_rank"]["n"] == 1 and tests["wilcoxon_signed_rank"]["p_value"] == 1.0
    assert tests["sign_test"]["p_value"] == pytest.approx(two_sided_sign_p(1, 1)) == 1.0
    gee = tests["gee_logistic"]
    assert gee["estimable"] and gee["participants"] == 10 and gee["trials"] == 400 and gee["df"] == 7
    assert gee["odds_ratio"] > 1 and gee["ci_low"] < 1 < gee["ci_high"] and gee["p_value"] > 0.05
    assert gee["covariates"] == ["controller", "plan_index"]
    median = found["summary"]["difference_median"]
    assert (median["median"], median["ci_low"], median["ci_high"]) == (0.0, 0.0, 0.0)


def test_a_small_effect_every_participant_shares_is_significant():
    found = comparison(results(paired_study(everyone_a_little)))
    tests = by_method(found)
    assert [r["difference"] for r in found["participants"]] == [0.1] * 10
    assert tests["sign_test"]["p_value"] == pytest.approx(two_sided_sign_p(10, 10)) == pytest.approx(2 / 1024)
    assert tests["wilcoxon_signed_rank"]["p_value"] == pytest.approx(enumerated_wilcoxon_p([0.1] * 10))
    assert tests["wilcoxon_signed_rank"]["p_value"] == pytest.approx(2 / 1024)
    gee = tests["gee_logistic"]
    assert gee["odds_ratio"] > 1 and gee["ci_low"] > 1 and gee["p_value"] < 0.05
    mean = found["summary"]["difference_mean"]
    assert mean["mean"] == pytest.approx(0.1) and mean["ci_low"] == pytest.approx(0.1)


def simulated_people(rng, people=30, trials=30, log_or=1.0, learning=0.03) -> list[dict]:
    """Outcomes from logit p = a_person + log_or [mixed] + learning * plan_index, a_person ~ N(0.3, 1)."""
    rows = []
    for p in range(people):
        a = rng.normal(0.3, 1.0)
        for i in range(trials):
            controller = "mixed" if (i + p) % 2 else "conventional"
            logit = a + log_or * (controller == "mixed") + learning * i
            outcome = "blocked" if rng.random() < 1 / (1 + math.exp(-logit)) else "overtaken"
            rows.append(trial(f"s{p:02d}", controller, outcome, i, i))
    return rows


def test_the_models_odds_ratio_has_the_direction_of_the_true_log_odds():
    rows = simulated_people(np.random.default_rng(7))
    better = gee_model(rows, lambda t: t["outcome"] in BLOCKING, "blocking", "conventional", "mixed")
    # the population-averaged odds ratio of a true conditional e^1 (30 people x 30 trials): above 1
    assert 1 < better["ci_low"] < better["odds_ratio"] < better["ci_high"] and better["df"] == 27
    assert better["p_value"] < 0.01 and better["position_odds_ratio"] > 1  # people learn
    swapped = gee_model(rows, lambda t: t["outcome"] in BLOCKING, "blocking", "mixed", "conventional")
    assert swapped["odds_ratio"] == pytest.approx(1 / better["odds_ratio"], rel=1e-4)
    assert swapped["p_value"] == pytest.approx(better["p_value"], rel=1e-3)
    worse = simulated_people(np.random.default_rng(7), log_or=-1.0)
    assert (
        gee_model(worse, lambda t: t["outcome"] in BLOCKING, "blocking", "conventional", "mixed")["ci_high"]
        < 1
    )


def reason(rows: list[dict]) -> str | None:
    return by_method(compare(rows, "blocking", BLOCKING, "conventional", "mixed"))["gee_logistic"]["reason"]


def test_degenerate_data_is_not_estimable_with_the_reason():
    one = [
        trial("a", c, o, i, i)
        for i in range(6)
        for c, o in (("conventional", "overtaken"), ("mixed", "blocked"))
    ]
    assert reason(one) == "not estimable: 1 participant(s); a model clustered on participant needs several"
    every = [dict(t, participant_id=p) for p in "abcde" for t in one]  # mixed always blocks
    assert (
        reason(every)
        == "not estimable: every conventional trial is a failure: the odds ratio is infinite (separation)"
    )
    mixed_always = [
        trial(p, c, "blocked" if c == "mixed" or i % 2 else "overtaken", i, i)
        for p in "abcde"
        for i in range(6)
        for c in ("conventional", "mixed")
    ]
    assert "every mixed trial is a success: the odds ratio is infinite" in reason(mixed_always)
    alike = [dict(t, outcome="blocked") for t in every]
    assert reason(alike) == "not estimable: every trial of both controllers has the same outcome (success)"
    found = compare(alike, "blocking", BLOCKING, "conventional", "mixed")
    for method in ("wilcoxon_signed_rank", "sign_test"):
        test = by_method(found)[method]
        assert test["p_value"] is None and test["estimable"] is False
        assert test["reason"] == "not estimable: no participant's rate differs between the controllers"
    # five participants racing identically: the sandwich variance is 0, not a certainty
    same = [
        trial(p, c, "blocked" if (i + (c == "mixed")) % 3 else "overtaken", i, i)
        for p in "abcde"
        for i in range(9)
        for c in ("conventional", "mixed")
    ]
    assert reason(same) == "not estimable: the participants' data are identical: the clustered variance is 0"
    # people who block from their sixth trial on, whatever the controller: separated by plan position
    learners = [
        trial(p, c, "blocked" if i >= 5 else "overtaken", i, i)
        for p in "abcdef"
        for i in range(10)
        for c in ("conventional", "mixed")
    ]
    assert reason(learners).startswith("not estimable: separation: Perfect separation")
    three = [t for t in simulated_people(np.random.default_rng(1), people=3)]
    assert reason(three) == "not estimable: 3 participants for 3 coefficients (t needs K - p >= 1)"


def test_a_missing_or_constant_plan_position_is_left_out_of_the_model_and_said():
    rows = simulated_people(np.random.default_rng(3), people=8, trials=12)
    rows[5]["plan_index"] = None
    gee = by_method(compare(rows, "blocking", BLOCKING, "conventional", "mixed"))["gee_logistic"]
    assert gee["covariates"] == ["controller"] and gee["note"].startswith("plan_index missing")
    assert gee["estimable"] and gee["df"] == 6 and gee["position_odds_ratio"] is None
    flat = [dict(t, plan_index=0) for t in rows]
    assert by_method(compare(flat, "blocking", BLOCKING, "conventional", "mixed"))["gee_logistic"][
        "note"
    ] == ("plan_index constant: fitted without it")


def test_withdrawn_practice_and_unfinished_trials_never_count_and_are_counted():
    rows = paired_study(everyone_a_little)
    rows += [trial("p03", "mixed", "overtaken", 99, 50, practice=1)] * 3
    rows += [
        trial("p04", "mixed", None, 98, 51, status="aborted"),
        trial("p04", "mixed", None, 97, 52, status="invalid"),
    ]
    rows += [trial("p05", "conventional", "overtaken", 96, 53, status="invalid")]
    withdrawn = [
        trial("w01", c, "overtaken" if c == "mixed" else "blocked", i, i)
        for i in range(20)
        for c in ("conventional", "mixed")
    ]
    people = [{"id": "w01", "status": "withdrawn"}, {"id": "p01", "status": "done"}]
    data = results(rows + withdrawn, participants=people)
    by_trial = data["excluded"].pop("by_trial")
    assert data["excluded"] == {
        "total": 46,
        "withdrawn": {"participants": ["w01"], "trials": 40},
        "pilot": {"participants": [], "trials": 0, "reason": "pilot participant"},
        "not_finished": {"aborted": 1, "invalid": 2},
        "practice": 3,
        "data_quality": {"trials": 0, "by_rule": {}},
        "no_outcome": 0,
    }
    reasons = [t["reason"] for t in by_trial]
    assert reasons.count("withdrawn") == 40 and reasons.count("practice") == 3 and len(by_trial) == 46
    assert data["trials"] == 400
    assert "w01" not in {r["participant_id"] for r in data["per_participant"]}
    assert "human w01" not in {g["group"] for g in data["groups"]}
    found = comparison(data)
    assert len(found["participants"]) == 10 and found["pooled"]["pairs"] == 200
    # without the withdrawal, w01's 20 pairs towards conventional would count
    kept = comparison(results(rows + withdrawn))
    assert len(kept["participants"]) == 11 and kept["pooled"]["pairs"] == 220


def test_every_pair_of_three_controllers_and_both_rates_are_compared():
    rows = [
        trial(p, c, "collision" if c == "conventional" else "blocked", i, i)
        for p in "abcdef"
        for i in range(4)
        for c in ("conventional", "mixed", "safe")
    ]
    found = results(rows)["participant_analysis"]
    assert [(c["metric"], c["first"], c["second"]) for c in found] == [
        ("blocking", "conventional", "mixed"),
        ("clean", "conventional", "mixed"),
        ("blocking", "conventional", "safe"),
        ("clean", "conventional", "safe"),
        ("blocking", "mixed", "safe"),
        ("clean", "mixed", "safe"),
    ]
    clean = found[1]
    assert [r["difference"] for r in clean["participants"]] == [1.0] * 6
    assert by_method(clean)["sign_test"]["p_value"] == pytest.approx(2 / 64)
    for test in (t for c in found for t in c["tests"]):
        assert {"method", "metric", "first", "second", "p_value", "estimable", "reason"} <= set(test)


def test_a_participant_with_one_controller_only_is_listed_and_left_out():
    rows = paired_study(everyone_a_little) + [trial("solo", "mixed", "blocked", 1, 0)]
    found = comparison(results(rows))
    assert found["incomplete"] == ["solo"] and found["summary"]["n"] == 10
    assert by_method(found)["gee_logistic"]["participants"] == 10

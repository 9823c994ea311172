"""Controllers compared by participant: the analysis of a human study.

A person's trials are correlated and the controller's effect differs between people, so human
trials are analysed with the participant as the unit. For a rate (blocking or clean) and two
controllers ``first`` and ``second``:

- each participant's rate under each controller (fractions) and the difference second - first;
- the exact Wilcoxon signed-rank test and the exact sign test on those differences, the median
  difference with its distribution-free (order-statistic) 95 % interval, the mean difference
  and each controller's mean rate with 95 % t intervals (the paired plot);
- a GEE logistic regression of the trial's outcome on the controller and the trial's position in
  the plan, clustered on participant (exchangeable working correlation, the Mancl-DeRouen
  bias-reduced sandwich covariance, t reference with K - p degrees of freedom for K
  participants and p coefficients): the odds ratio second / first with its 95 % interval and p.

Every test object names its method, metric, controllers and p-value; where a quantity cannot be
estimated it says so (``estimable`` False, ``reason`` "not estimable: ...") with p None.
Trials must already be the measured ones (finished, non-practice, of participants still in).
"""

from __future__ import annotations

import math
import warnings
from collections import defaultdict
from collections.abc import Callable, Iterable, Mapping, Sequence
from fractions import Fraction
from itertools import combinations
from typing import Any

import numpy as np
from scipy import stats

LEVEL = 0.95
"""Coverage of every interval [-]."""

ENUMERATION_MAX = 16
"""Non-zero differences up to which a Wilcoxon test with tied ranks enumerates all 2^n signs [-]."""

MAX_LOG_ODDS = 20.0
"""A log odds ratio or its standard error above this is a diverging (separated) fit, not an estimate."""

TINY_SE = 1e-8
"""A clustered standard error below this (log-odds) means identical participants, not certainty."""


def _test(method: str, metric: str, first: str, second: str, **fields: Any) -> dict[str, Any]:
    """A test object: what it is, then its fields; estimable until ``_not_estimable`` says otherwise."""
    return {
        "method": method,
        "metric": metric,
        "first": first,
        "second": second,
        "p_value": None,
        "estimable": True,
        "reason": None,
        **fields,
    }


def _not_estimable(test: dict[str, Any], why: str) -> dict[str, Any]:
    return {**test, "p_value": None, "estimable": False, "reason": f"not estimable: {why}"}


def _difference(one: Mapping[str, int], two: Mapping[str, int]) -> float:
    """count2 / n2 - count1 / n1 computed exactly, so equal differences tie (0.3 - 0.2 == 0.1)."""
    return float(Fraction(two["count"], two["n"]) - Fraction(one["count"], one["n"]))


def participant_rates(
    trials: Iterable[Mapping[str, Any]], success: Callable[[Mapping], bool], first: str, second: str
) -> tuple[list[dict[str, Any]], list[str]]:
    """Each participant's rate under both controllers, and the ids who raced only one of them.

    Rows: participant_id, first and second ({n, count, rate}; rates as fractions) and difference
    (second rate - first rate, exact to the float), sorted by id.
    """
    by_person: dict[str, dict[str, list[bool]]] = defaultdict(lambda: defaultdict(list))
    for t in trials:
        if t["controller"] in (first, second):
            by_person[t["participant_id"]][t["controller"]].append(bool(success(t)))
    rows, incomplete = [], []
    for person in sorted(by_person):
        outcomes = by_person[person]
        if not (outcomes[first] and outcomes[second]):
            incomplete.append(person)
            continue
        one, two = (
            {"n": len(outcomes[c]), "count": sum(outcomes[c]), "rate": sum(outcomes[c]) / len(outcomes[c])}
            for c in (first, second)
        )
        rows.append(
            {"participant_id": person, "first": one, "second": two, "difference": _difference(one, two)}
        )
    return rows, incomplete


def mean_interval(values: Sequence[float], level: float = LEVEL) -> dict[str, Any]:
    """Mean with its t interval (Student, n - 1 degrees of freedom); bounds None for n < 2."""
    n = len(values)
    if n == 0:
        return {"mean": None, "ci_low": None, "ci_high": None, "n": 0}
    mean = float(np.mean(values))
    if n < 2:
        return {"mean": mean, "ci_low": None, "ci_high": None, "n": n}
    half = float(stats.t.ppf(0.5 + level / 2, n - 1) * np.std(values, ddof=1) / math.sqrt(n))
    return {"mean": mean, "ci_low": mean - half, "ci_high": mean + half, "n": n}


def median_interval(values: Sequence[float], level: float = LEVEL) -> dict[str, Any]:
    """Median with its distribution-free order-statistic interval [x_(k), x_(n+1-k)].

    k is the largest rank with 2 P(Binomial(n, 1/2) <= k - 1) <= 1 - level, so the coverage
    (returned, [-]) is at least ``level``; no such k below n = 6 at 95 %: bounds None and a reason.
    """
    n = len(values)
    if n == 0:
        return {"median": None, "ci_low": None, "ci_high": None, "coverage": None, "reason": "no participant"}
    ordered = sorted(values)
    median = float(np.median(ordered))
    k = 0
    while k + 1 <= n // 2 and 2 * stats.binom.cdf(k, n, 0.5) <= 1 - level:
        k += 1
    if k == 0:
        why = f"not estimable: {n} participant(s); a {100 * level:.0f} % order-statistic interval needs 6"
        return {"median": median, "ci_low": None, "ci_high": None, "coverage": None, "reason": why}
    coverage = 1 - 2 * float(stats.binom.cdf(k - 1, n, 0.5))
    return {
        "median": median,
        "ci_low": ordered[k - 1],
        "ci_high": ordered[n - k],
        "coverage": coverage,
        "reason": None,
    }


def _tied_exact_p(nonzero: Sequence[float]) -> float:
    """Two-sided p of W+ over all 2^n sign patterns of the mid-ranks of |d| (scipy.stats.permutation_test).

    The exact conditional null distribution given the ties (what scipy.stats.wilcoxon's
    PermutationMethod computes, here with a vectorised statistic: 2^16 patterns in 0.3 s).
    """
    ranks = stats.rankdata(np.abs(nonzero))

    def positive_rank_sum(d: np.ndarray, axis: int) -> np.ndarray:
        return np.sum(np.where(d > 0, ranks, 0.0), axis=axis)

    result = stats.permutation_test(
        (np.asarray(nonzero, dtype=float),),
        positive_rank_sum,
        permutation_type="samples",
        vectorized=True,
        n_resamples=np.inf,
        batch=2**14,
    )
    return float(result.pvalue)


def wilcoxon_test(differences: Sequence[float], metric: str, first: str, second: str) -> dict[str, Any]:
    """Two-sided Wilcoxon signed-rank test of the participants' differences.

    Zeros are dropped (Wilcoxon's own rule), n counts the rest; statistic min(W+, W-). Without
    tied |differences| the exact null distribution (scipy.stats.wilcoxon, ``method="exact"``);
    with ties the exact conditional one, every sign pattern of the mid-ranks enumerated, up to
    n = ENUMERATION_MAX; beyond, the normal approximation with tie and continuity corrections
    (scipy.stats.wilcoxon, ``method="asymptotic"``). ``variant`` says which.
    """
    nonzero = [d for d in differences if d != 0]
    zeros = len(differences) - len(nonzero)
    test = _test("wilcoxon_signed_rank", metric, first, second, n=len(nonzero), zeros=zeros, statistic=None)
    if not nonzero:
        return {
            **_not_estimable(test, "no participant's rate differs between the controllers"),
            "variant": None,
        }
    ranks = stats.rankdata(np.abs(nonzero))
    plus = float(sum(r for r, d in zip(ranks, nonzero, strict=True) if d > 0))
    statistic = min(plus, float(ranks.sum()) - plus)
    if len(set(ranks)) == len(ranks):
        variant, p = "exact", stats.wilcoxon(nonzero, method="exact").pvalue
    elif len(nonzero) <= ENUMERATION_MAX:
        variant, p = "exact conditional (tied ranks, all sign patterns)", _tied_exact_p(nonzero)
    else:
        variant = "normal approximation (tie and continuity corrected)"
        p = stats.wilcoxon(nonzero, method="asymptotic").pvalue
    return {**test, "variant": variant, "statistic": statistic, "p_value": min(1.0, float(p))}


def sign_test(differences: Sequence[float], metric: str, first: str, second: str) -> dict[str, Any]:
    """Exact two-sided sign test: binomial test at 1/2 of the positive among the non-zero differences."""
    positive = sum(1 for d in differences if d > 0)
    negative = sum(1 for d in differences if d < 0)
    test = _test(
        "sign_test",
        metric,
        first,
        second,
        n=positive + negative,
        positive=positive,
        negative=negative,
        zeros=len(differences) - positive - negative,
    )
    if positive + negative == 0:
        return _not_estimable(test, "no participant's rate differs between the controllers")
    return {**test, "p_value": float(stats.binomtest(positive, positive + negative, 0.5).pvalue)}


def _model_data(
    trials: Sequence[Mapping[str, Any]], success: Callable[[Mapping], bool], second: str
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray | None, str | None]:
    """Outcome (0/1), controller (1 = second), participant codes, position (or None, and why not)."""
    y = np.array([float(bool(success(t))) for t in trials])
    x = np.array([float(t["controller"] == second) for t in trials])
    people = sorted({t["participant_id"] for t in trials})
    groups = np.array([people.index(t["participant_id"]) for t in trials])
    positions = [t.get("plan_index") for t in trials]
    if any(p is None or not math.isfinite(p) for p in positions):
        return y, x, groups, None, "plan_index missing on some trials: fitted without it"
    if len(set(positions)) < 2:
        return y, x, groups, None, "plan_index constant: fitted without it"
    return y, x, groups, np.array(positions, dtype=float), None


def _separation(y: np.ndarray, x: np.ndarray, first: str, second: str) -> str | None:
    """Why the controller's odds ratio is 0 or infinite (one controller's outcomes all alike), or None."""
    if y.min() == y.max():
        return f"every trial of both controllers has the same outcome ({'success' if y[0] else 'failure'})"
    for name, side in ((first, 0.0), (second, 1.0)):
        outcomes = y[x == side]
        if outcomes.min() == outcomes.max():
            all_success = bool(outcomes[0])
            infinite = all_success == (side == 1.0)  # second always succeeds or first always fails
            what = "success" if all_success else "failure"
            return f"every {name} trial is a {what}: the odds ratio is {'infinite' if infinite else 0} (separation)"
    return None


def _fit(model: Any) -> Any:
    """The GEE fit (bias-reduced covariance), or why it is no estimate (str)."""
    from statsmodels.tools.sm_exceptions import PerfectSeparationError

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            fit = model.fit(cov_type="bias_reduced")
        except (np.linalg.LinAlgError, PerfectSeparationError, ValueError, FloatingPointError) as error:
            return f"the GEE fit failed ({type(error).__name__}: {error})"
    trouble = [str(w.message) for w in caught if "separation" in str(w.message).lower()]
    if trouble:
        return f"separation: {trouble[0]}"
    b, se = float(fit.params[1]), float(fit.bse[1])
    if not fit.converged:
        return "the GEE fit did not converge"
    if not (math.isfinite(b) and math.isfinite(se)):
        return "the GEE fit gave a non-finite coefficient or standard error"
    if abs(b) > MAX_LOG_ODDS or se > MAX_LOG_ODDS:
        return f"the fit diverges (log odds ratio {b:.3g}, standard error {se:.3g}): separation"
    if se < TINY_SE:
        return "the participants' data are identical: the clustered variance is 0"
    return fit


def gee_model(
    trials: Iterable[Mapping[str, Any]],
    success: Callable[[Mapping], bool],
    metric: str,
    first: str,
    second: str,
) -> dict[str, Any]:
    """Odds ratio second / first of the outcome from a GEE logistic model clustered on participant.

    logit P(success) = b0 + b1 [controller = second] + b2 plan_index; Exchangeable working
    correlation, bias-reduced (Mancl-DeRouen) sandwich covariance, Wald t with K - p degrees of
    freedom (K participants, p coefficients). odds_ratio with ci_low..ci_high (95 %) and p_value;
    position_odds_ratio per plan position [1/trial]; correlation the estimated within-participant
    correlation [-].
    """
    import statsmodels.api as sm

    rows = [t for t in trials if t["controller"] in (first, second)]
    people = {t["participant_id"] for t in rows}
    test = _test(
        "gee_logistic",
        metric,
        first,
        second,
        participants=len(people),
        trials=len(rows),
        correlation_structure="exchangeable",
        covariance="bias_reduced (Mancl-DeRouen)",
        covariates=["controller"],
        note=None,
        odds_ratio=None,
        ci_low=None,
        ci_high=None,
        df=None,
        position_odds_ratio=None,
        correlation=None,
    )
    if len(people) < 2:
        return _not_estimable(
            test, f"{len(people)} participant(s); a model clustered on participant needs several"
        )
    y, x, groups, position, note = _model_data(rows, success, second)
    test["note"] = note
    why = _separation(y, x, first, second)
    if why:
        return _not_estimable(test, why)
    columns = [np.ones_like(y), x] + ([] if position is None else [position])
    test["covariates"] = ["controller"] + ([] if position is None else ["plan_index"])
    df = len(people) - len(columns)
    if df < 1:
        return _not_estimable(
            test, f"{len(people)} participants for {len(columns)} coefficients (t needs K - p >= 1)"
        )
    model = sm.GEE(
        y,
        np.column_stack(columns),
        groups=groups,
        family=sm.families.Binomial(),
        cov_struct=sm.cov_struct.Exchangeable(),
    )
    fit = _fit(model)
    if isinstance(fit, str):
        return _not_estimable(test, fit)
    b, se = float(fit.params[1]), float(fit.bse[1])
    quantile = float(stats.t.ppf(0.5 + LEVEL / 2, df))
    return {
        **test,
        "odds_ratio": math.exp(b),
        "ci_low": math.exp(b - quantile * se),
        "ci_high": math.exp(b + quantile * se),
        "p_value": float(2 * stats.t.sf(abs(b / se), df)),
        "df": df,
        "position_odds_ratio": math.exp(float(fit.params[2])) if position is not None else None,
        "correlation": float(np.atleast_1d(model.cov_struct.dep_params)[0]),
    }


def compare(
    trials: Sequence[Mapping[str, Any]], metric: str, outcomes: frozenset[str], first: str, second: str
) -> dict[str, Any]:
    """The whole participant-level comparison of one rate between two controllers.

    metric, first, second, participants (``participant_rates`` rows), incomplete (ids with one
    controller only, left out), summary (each controller's mean rate and the mean difference
    with t intervals, the median difference with its order-statistic interval; fractions) and
    tests (Wilcoxon, sign test, GEE).
    """

    def success(t: Mapping) -> bool:
        return t["outcome"] in outcomes

    rows, incomplete = participant_rates(trials, success, first, second)
    differences = [r["difference"] for r in rows]
    complete = {r["participant_id"] for r in rows}
    return {
        "metric": metric,
        "first": first,
        "second": second,
        "participants": rows,
        "incomplete": incomplete,
        "summary": {
            "n": len(rows),
            "first_mean": mean_interval([r["first"]["rate"] for r in rows]),
            "second_mean": mean_interval([r["second"]["rate"] for r in rows]),
            "difference_mean": mean_interval(differences),
            "difference_median": median_interval(differences),
        },
        "tests": [
            wilcoxon_test(differences, metric, first, second),
            sign_test(differences, metric, first, second),
            gee_model([t for t in trials if t["participant_id"] in complete], success, metric, first, second),
        ],
    }


def analyse(
    trials: Iterable[Mapping[str, Any]], controllers: Sequence[str], metrics: Mapping[str, frozenset[str]]
) -> list[dict[str, Any]]:
    """``compare`` for every metric and every pair of ``controllers`` (in that order) with human trials.

    trials: measured trials; only those against a human opponent count here.
    """
    human = [t for t in trials if t["opponent_kind"] == "human"]
    present = [c for c in controllers if any(t["controller"] == c for t in human)]
    return [
        compare(human, metric, outcomes, first, second)
        for first, second in combinations(present, 2)
        for metric, outcomes in metrics.items()
    ]


def _pct(value: float | None, sign: bool = False) -> str:
    return "-" if value is None else f"{100 * value:{'+' if sign else ''}.1f} %"


def _interval(low: float | None, high: float | None, sign: bool = False) -> str:
    return "" if low is None or high is None else f" [{_pct(low, sign)}, {_pct(high, sign)}]"


def _p(test: Mapping[str, Any]) -> str:
    if not test.get("estimable", True):
        return test["reason"]
    p = test["p_value"]
    if p is None:
        return "p -"
    return f"p {p:.2e}" if p < 0.001 else f"p {p:.4f}"


def _test_lines(comparison: Mapping[str, Any]) -> list[str]:
    wilcoxon, sign, gee = comparison["tests"]
    model = f"GEE logistic on {' + '.join(gee['covariates'])}, by participant (exchangeable, bias-reduced"
    model += f", t {gee['df']} df)" if gee["df"] else ")"
    odds = ""
    if gee["estimable"]:
        odds = f"odds ratio {gee['odds_ratio']:.3g} [{gee['ci_low']:.3g}, {gee['ci_high']:.3g}], "
    lines = [
        f"  Wilcoxon signed-rank ({wilcoxon['variant'] or '-'}): n {wilcoxon['n']} ({wilcoxon['zeros']} zero), "
        f"{_p(wilcoxon)}",
        f"  sign test (exact): {sign['positive']} up, {sign['negative']} down ({sign['zeros']} zero), {_p(sign)}",
        f"  {model}: {odds}{_p(gee)}" + (f" ({gee['note']})" if gee["note"] else ""),
    ]
    pooled = comparison.get("pooled")
    if pooled and pooled["method"]:
        name = "McNemar exact" if pooled["method"] == "mcnemar" else "Fisher exact"
        lines.append(
            f"  pooled {name}, {pooled['pairs']} trial pairs, TREATS TRIALS AS INDEPENDENT: {_p(pooled)}"
        )
    return lines


def format_comparison(comparison: Mapping[str, Any]) -> str:
    """One comparison as text: a row per participant, the means and median, then every test."""
    first, second = comparison["first"], comparison["second"]
    summary = comparison["summary"]
    lines = [
        f"{comparison['metric']} rate, {first} vs {second}: {summary['n']} participant(s), "
        f"difference = {second} - {first}",
        f"  {'participant':<16}{first:>22}{second:>22}{'difference':>14}",
    ]
    for row in comparison["participants"]:
        cells = [f"{_pct(row[s]['rate'])} ({row[s]['count']}/{row[s]['n']})" for s in ("first", "second")]
        lines.append(
            f"  {row['participant_id']:<16}{cells[0]:>22}{cells[1]:>22}{_pct(row['difference'], True):>14}"
        )
    means = [summary[k] for k in ("first_mean", "second_mean", "difference_mean")]
    lines.append(
        f"  {'mean [95 % CI]':<16}{_pct(means[0]['mean']):>22}{_pct(means[1]['mean']):>22}{_pct(means[2]['mean'], True):>14}"
        f"{_interval(means[2]['ci_low'], means[2]['ci_high'], True)}"
    )
    median = summary["difference_median"]
    if median["coverage"]:
        said = f" (order statistics, coverage {100 * median['coverage']:.1f} %)"
    else:
        said = f" ({median['reason']})" if median["reason"] else ""
    interval = _interval(median["ci_low"], median["ci_high"], True)
    lines.append(f"  median difference {_pct(median['median'], True)}{interval}{said}")
    if comparison["incomplete"]:
        lines.append(f"  left out (one controller only): {', '.join(comparison['incomplete'])}")
    return "\n".join(lines + _test_lines(comparison))


def format_exclusions(excluded: Mapping[str, Any]) -> str:
    """The left-out trials by reason, on one line."""
    parts = []
    gone = excluded["withdrawn"]
    if gone["participants"]:
        parts.append(f"{gone['trials']} of withdrawn participant(s) {', '.join(gone['participants'])}")
    pilots = excluded.get("pilot") or {}
    if pilots.get("participants"):
        parts.append(f"{pilots['trials']} of pilot participant(s) {', '.join(pilots['participants'])}")
    parts += [f"{n} {status}" for status, n in excluded["not_finished"].items()]
    if excluded["practice"]:
        parts.append(f"{excluded['practice']} practice")
    quality = excluded.get("data_quality", {"trials": 0, "by_rule": {}})
    if quality["trials"]:
        parts.append(f"{quality['trials']} by data quality")
    if quality["by_rule"]:
        parts.append("rules failed: " + ", ".join(f"{r} {n}" for r, n in quality["by_rule"].items()))
    if excluded["no_outcome"]:
        parts.append(f"{excluded['no_outcome']} no outcome")
    return f"excluded {excluded['total']} trial(s)" + (f": {'; '.join(parts)}" if parts else "")


def summarise(
    values: list[tuple[str, str | None, float]], controllers: list[str | None], metric: str
) -> dict[str, Any]:
    """Per controller: each participant's mean, then their mean with its t interval; and the
    paired Wilcoxon test for each pair of controllers (participants with both)."""
    per_person: dict[str | None, dict[str, list[float]]] = defaultdict(lambda: defaultdict(list))
    for person, controller, value in values:
        per_person[controller][person].append(value)
    means = {c: {p: sum(v) / len(v) for p, v in people.items()} for c, people in per_person.items()}
    rows = []
    for controller in controllers:
        people = means.get(controller, {})
        interval = mean_interval(list(people.values()))
        answers = sum(len(v) for v in per_person.get(controller, {}).values())
        rows.append({"controller": controller, **interval, "answers": answers})
    tests = []
    for first, second in combinations([c for c in controllers if c is not None], 2):
        both = sorted(set(means.get(first, {})) & set(means.get(second, {})))
        differences = [means[second][p] - means[first][p] for p in both]
        tests.append(wilcoxon_test(differences, metric, first, second) | {"participants": len(both)})
    return {
        "per_controller": rows,
        "tests": tests,
        "participants": [
            {
                "participant_id": p,
                "means": {str(c): means[c][p] for c in controllers if p in means.get(c, {})},
            }
            for p in sorted({p for people in means.values() for p in people})
        ],
    }

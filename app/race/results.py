"""Results of stored trials: outcome rates with Wilson intervals, and paired controller comparisons.

Works on trial rows as the Store returns them (``participant_id``, ``study_id``, ``controller``,
``opponent_kind``, ``seed``, ``status``, ``practice``, ``outcome``). Only finished, measured
(non-practice) trials of participants who have not withdrawn count (``exclusions`` counts the
rest, by reason). Four rates per cell, each a fraction with its 95 % Wilson interval:
blocking (``blocked`` + ``collision``, as the paper counts it), clean (``blocked`` alone: blocked
without a collision), collision and overtake.

Pairs: two trials pair up when they share participant, study, opponent kind and start seed but
differ in controller (a participant's plan gives both controllers the same seeds; a simulated
study gives trial i of every cell the seed ``seed + i``). With at least one pair two controllers
are compared by the exact McNemar test on the pairs; with none, by Fisher's exact test on all
their trials. Both the blocking and the clean rate are tested, for every pair of controllers.
These pooled tests treat every trial as independent: right for simulated studies, not for a
human group (a person's trials are correlated), whose headline is ``participant_analysis``
(``app.race.human_analysis``: participant-level paired tests and a GEE model).
"""

from __future__ import annotations

from collections import defaultdict
from collections.abc import Callable, Iterable, Mapping
from itertools import combinations
from typing import Any

from app.race.exclusion import ExclusionRules, exclusion_reason, trial_failures
from app.race.human_analysis import analyse
from app.race.players import CONTROLLERS, SIMULATED_OPPONENTS
from app.race.stats import fisher_exact, mcnemar_exact, wilson_interval
from app.race.study import PAPER_BLOCKING_RATE
from app.race.trial import OUTCOMES

BLOCKING_OUTCOMES = frozenset({"blocked", "collision"})
"""Outcomes the paper counts as a successful block."""

METRIC_OUTCOMES = {
    "blocking": BLOCKING_OUTCOMES,
    "clean": frozenset({"blocked"}),
    "collision": frozenset({"collision"}),
    "overtake": frozenset({"overtaken"}),
}
"""The outcomes each reported rate counts."""

TESTED_METRICS = ("blocking", "clean")
"""Rates compared between controllers by the paired test."""

SHOWN_CONTROLLERS = ("conventional", "mixed")
"""Controllers every group lists, even without trials; others appear when the data has them."""

OPPONENT_ORDER = (*SIMULATED_OPPONENTS, "human")
"""Order of the opponent groups (the paper's figure, then ours)."""


def measured(trials: Iterable[Mapping[str, Any]]) -> list[Mapping[str, Any]]:
    """The finished, non-practice trials with a known outcome."""
    return [
        t
        for t in trials
        if t.get("status") == "finished" and not t.get("practice") and t.get("outcome") in OUTCOMES
    ]


WITHDRAWN = "withdrawn"
"""Participant status whose trials never count."""

POOLED_NOTES = {
    "simulated": "simulated trials: independent, so pooled trials are the right unit",
    "human": "treats every trial as independent (pooled over participants): for a human group the "
    "participant-level analysis is the headline",
    "participant": "one participant's trials, treated as independent",
}
"""What each group's pooled test assumes, by kind of group."""


def exclusions(
    trials: Iterable[Mapping[str, Any]],
    withdrawn: Iterable[str] = (),
    pilots: Iterable[str] = (),
    *,
    rules: ExclusionRules | None = None,
) -> tuple[list[Mapping[str, Any]], dict[str, Any]]:
    """The trials that count, and why the others do not.

    Each left-out trial is counted under the first reason that applies, in this order: its
    participant withdrew (any status); its participant is a pilot (``pilots``: their ids, when
    pilots are left out); not finished (by status: aborted, invalid, running, ...); practice; it
    fails an exclusion rule (``app.race.exclusion.trial_failures``: ``rules``, or those recorded
    with the trial when None); no known outcome. Returns (kept, {total, withdrawn: {participants,
    trials}, pilot: {participants, trials}, not_finished: {status: trials}, practice,
    data_quality: {trials, by_rule: {rule: trials that failed it, invalid ones included}},
    no_outcome, by_trial: [{trial_id, participant_id, reason, rules}] of every left-out trial}).
    """
    gone = set(withdrawn)
    pilot_ids = set(pilots) - gone
    kept, out_by = [], {"withdrawn": 0, "pilot": 0, "practice": 0, "data_quality": 0, "no_outcome": 0}
    not_finished: dict[str, int] = defaultdict(int)
    by_rule: dict[str, int] = defaultdict(int)
    by_trial = []
    for t in trials:
        failures = trial_failures(t, rules)
        reason = exclusion_reason(t, gone, failures, OUTCOMES, pilot_ids)
        if reason is None:
            kept.append(t)
            continue
        if reason in out_by:
            out_by[reason] += 1
        else:
            not_finished[reason] += 1
        if reason in ("invalid", "data_quality"):
            for failure in failures:
                by_rule[failure.rule] += 1
        by_trial.append(
            {
                "trial_id": t.get("id"),
                "participant_id": t["participant_id"],
                "reason": reason,
                "rules": [f.rule for f in failures],
            }
        )
    total = sum(out_by.values()) + sum(not_finished.values())
    return kept, {
        "total": total,
        "withdrawn": {"participants": sorted(gone), "trials": out_by["withdrawn"]},
        "pilot": {
            "participants": sorted(pilot_ids),
            "trials": out_by["pilot"],
            "reason": "pilot participant",
        },
        "not_finished": dict(sorted(not_finished.items())),
        "practice": out_by["practice"],
        "data_quality": {"trials": out_by["data_quality"], "by_rule": dict(sorted(by_rule.items()))},
        "no_outcome": out_by["no_outcome"],
        "by_trial": by_trial,
    }


def paper_rates(opponent: str, controller: str) -> dict[str, float | None]:
    """The rates the paper reports for a cell (blocking, and overtake = 1 - blocking), else None."""
    blocking = PAPER_BLOCKING_RATE.get((opponent, controller))
    return {
        "blocking": blocking,
        "clean": None,
        "collision": None,
        "overtake": None if blocking is None else round(1.0 - blocking, 6),
    }


def cell(trials: Iterable[Mapping[str, Any]]) -> dict[str, Any]:
    """Counts and rates of a set of trials.

    Returns n, blocked, collision, overtaken, blocking (blocked + collision), blocking_rate with
    its 95 % Wilson interval ci_low..ci_high, clean_rate, and ``rates``: for each of blocking,
    clean, collision and overtake its count, rate, ci_low and ci_high; rates as fractions, None
    when n = 0.
    """
    trials = list(trials)
    n = len(trials)
    counts = {k: sum(1 for t in trials if t["outcome"] == k) for k in ("blocked", "collision", "overtaken")}
    rates = {}
    for metric, outcomes in METRIC_OUTCOMES.items():
        count = sum(1 for t in trials if t["outcome"] in outcomes)
        low, high = wilson_interval(count, n)
        rates[metric] = {
            "count": count,
            "rate": count / n if n else None,
            "ci_low": low if n else None,
            "ci_high": high if n else None,
        }
    blocking = rates["blocking"]
    return {
        "n": n,
        **counts,
        "blocking": blocking["count"],
        "blocking_rate": blocking["rate"],
        "ci_low": blocking["ci_low"],
        "ci_high": blocking["ci_high"],
        "clean_rate": rates["clean"]["rate"],
        "rates": rates,
    }


def _opponent_rank(kind: str) -> tuple[int, str]:
    return (OPPONENT_ORDER.index(kind), kind) if kind in OPPONENT_ORDER else (len(OPPONENT_ORDER), kind)


def _controller_rank(controller: str) -> tuple[int, str]:
    known = (*CONTROLLERS, *(c for c in ("safe",) if c not in CONTROLLERS))
    return (known.index(controller), controller) if controller in known else (len(known), controller)


def controllers_of(trials: Iterable[Mapping[str, Any]]) -> list[str]:
    """conventional and mixed, then every other controller the trials hold, in a fixed order."""
    return sorted(set(SHOWN_CONTROLLERS) | {t["controller"] for t in trials}, key=_controller_rank)


def per_participant(trials: Iterable[Mapping[str, Any]]) -> list[dict[str, Any]]:
    """One row per (participant, opponent kind, controller) of the measured trials, as ``cell``."""
    groups: dict[tuple[str, str, str], list] = defaultdict(list)
    for t in measured(trials):
        groups[(t["participant_id"], t["opponent_kind"], t["controller"])].append(t)
    rows = [
        {"participant_id": p, "opponent": o, "controller": c, **cell(ts)} for (p, o, c), ts in groups.items()
    ]
    rows.sort(
        key=lambda r: (
            r["participant_id"] == "sim",
            r["participant_id"],
            _opponent_rank(r["opponent"]),
            _controller_rank(r["controller"]),
        )
    )
    return rows


def pair_up(
    trials: Iterable[Mapping[str, Any]], first: str = "conventional", second: str = "mixed"
) -> tuple[list[tuple[Mapping, Mapping]], list[Mapping]]:
    """(first, second) controller trial pairs of the same participant, study, opponent kind and seed.

    Several trials under one key pair in id order; the rest (and other controllers' trials) are
    returned as unpaired.
    """
    keyed: dict[tuple, dict[str, list]] = defaultdict(lambda: defaultdict(list))
    for t in trials:
        key = (t["participant_id"], t.get("study_id"), t["opponent_kind"], t["seed"])
        keyed[key][t["controller"]].append(t)
    pairs, unpaired = [], []
    for by_controller in keyed.values():
        one = sorted(by_controller.get(first, []), key=lambda t: t.get("id") or 0)
        two = sorted(by_controller.get(second, []), key=lambda t: t.get("id") or 0)
        k = min(len(one), len(two))
        pairs.extend(zip(one[:k], two[:k], strict=True))
        unpaired.extend(one[k:] + two[k:])
        for controller, rest in by_controller.items():
            if controller not in (first, second):
                unpaired.extend(rest)
    return pairs, unpaired


def paired_test(
    first: list[Mapping[str, Any]],
    second: list[Mapping[str, Any]],
    pairs: list[tuple[Mapping, Mapping]],
    success: Callable[[Mapping], bool],
) -> dict[str, Any]:
    """McNemar on ``pairs`` if there are any, else Fisher on all of ``first`` against ``second``.

    Returns method ('mcnemar', 'fisher', or None when a side has no trials), p_value, and the
    pair table: both, only_first, only_second, neither (counts of pairs).
    """
    table = {
        "both": sum(1 for a, b in pairs if success(a) and success(b)),
        "only_first": sum(1 for a, b in pairs if success(a) and not success(b)),
        "only_second": sum(1 for a, b in pairs if success(b) and not success(a)),
        "neither": sum(1 for a, b in pairs if not success(a) and not success(b)),
    }
    if pairs:
        method, p_value = "mcnemar", mcnemar_exact(table["only_first"], table["only_second"])
    elif first and second:
        yes_first, yes_second = sum(map(success, first)), sum(map(success, second))
        method = "fisher"
        p_value = fisher_exact(yes_first, len(first) - yes_first, yes_second, len(second) - yes_second)
    else:
        method, p_value = None, None
    return {"method": method, "p_value": p_value, **table}


def _groups(trials: list[Mapping[str, Any]]) -> list[tuple[str, str, str | None, list[Mapping]]]:
    """(name, opponent, participant or None, trials): each opponent kind (humans pooled), each human."""
    out = []
    for kind in sorted({t["opponent_kind"] for t in trials}, key=_opponent_rank):
        out.append((kind, kind, None, [t for t in trials if t["opponent_kind"] == kind]))
    people = sorted({t["participant_id"] for t in trials if t["opponent_kind"] == "human"})
    for person in people:
        group = [t for t in trials if t["participant_id"] == person and t["opponent_kind"] == "human"]
        out.append((f"human {person}", "human", person, group))
    return out


def _group_kind(opponent: str, person: str | None) -> str:
    if opponent != "human":
        return "simulated"
    return "human" if person is None else "participant"


def group_results(trials: Iterable[Mapping[str, Any]]) -> list[dict[str, Any]]:
    """Per group (each opponent kind, humans pooled, each human): every controller's cell, and tests.

    Each group: group (its name), opponent, participant_id (None for a pooled group), cells (one
    per controller of ``controllers_of``: controller, ``cell`` and ``paper`` rates), and tests:
    for every pair of controllers with trials in the group and each tested metric, the
    ``paired_test`` result with metric, first, second, pairs, unpaired and a note on what it
    assumes (``POOLED_NOTES``).
    """
    trials = measured(trials)
    names = controllers_of(trials)
    out = []
    for name, kind, person, group in _groups(trials):
        by_controller = {c: [t for t in group if t["controller"] == c] for c in names}
        cells = [{"controller": c, **cell(by_controller[c]), "paper": paper_rates(kind, c)} for c in names]
        tests = []
        for first, second in combinations([c for c in names if by_controller[c]], 2):
            pairs, unpaired = pair_up(by_controller[first] + by_controller[second], first, second)
            for metric in TESTED_METRICS:
                result = paired_test(
                    by_controller[first],
                    by_controller[second],
                    pairs,
                    lambda t, m=metric: t["outcome"] in METRIC_OUTCOMES[m],
                )
                tests.append(
                    {
                        "note": POOLED_NOTES[_group_kind(kind, person)],
                        "metric": metric,
                        "first": first,
                        "second": second,
                        "pairs": len(pairs),
                        "unpaired": len(unpaired),
                        **result,
                    }
                )
        out.append(
            {"group": name, "opponent": kind, "participant_id": person, "cells": cells, "tests": tests}
        )
    return out


def participant_analysis(
    trials: list[Mapping[str, Any]], groups: list[dict[str, Any]]
) -> list[dict[str, Any]]:
    """``human_analysis.analyse`` of the measured human trials, each comparison with the pooled
    McNemar / Fisher test of the same rate and controllers (``pooled``, labelled as such), or None."""
    pooled = next((g for g in groups if g["opponent"] == "human" and g["participant_id"] is None), None)
    tests = {(t["metric"], t["first"], t["second"]): t for t in (pooled or {"tests": []})["tests"]}
    comparisons = analyse(trials, controllers_of(trials), {m: METRIC_OUTCOMES[m] for m in TESTED_METRICS})
    for comparison in comparisons:
        comparison["pooled"] = tests.get((comparison["metric"], comparison["first"], comparison["second"]))
    return comparisons


def participant_counts(participants: Iterable[Mapping[str, Any]]) -> dict[str, int]:
    """Human participants (not 'sim') by status, 'deleted' tombstones included [-]."""
    counts: dict[str, int] = defaultdict(int)
    for p in participants:
        if p["id"] != "sim":
            counts[str(p.get("status"))] += 1
    return dict(sorted(counts.items()))


def results(
    trials: Iterable[Mapping[str, Any]],
    *,
    study_id: int | None = None,
    participants: Iterable[Mapping[str, Any]] = (),
    rules: ExclusionRules | None = None,
    include_pilots: bool = False,
) -> dict[str, Any]:
    """Everything the dashboard's results view shows, from the stored trials.

    study_id: count only that study's simulated trials (human trials always count).
    participants: the participant rows (id, status, pilot); trials of those whose status is
    'withdrawn' never count, nor those of pilots unless ``include_pilots``. rules: the exclusion
    rules every trial is judged by; None: each by the rules recorded with it (what its live
    session judged it by). ``excluded`` says how many trials were left out and why
    (``exclusions``; trials of other studies are not counted there); ``rules`` the rules applied;
    ``quality`` each human trial's data quality (``quality_rows``).
    """
    rows = [
        t for t in trials if study_id is None or t["participant_id"] != "sim" or t.get("study_id") == study_id
    ]
    people = list(participants)
    withdrawn = [p["id"] for p in people if p.get("status") == WITHDRAWN]
    pilots = [] if include_pilots else [p["id"] for p in people if p.get("pilot")]
    kept, excluded = exclusions(rows, withdrawn, pilots, rules=rules)
    groups = group_results(kept)
    return {
        "study_id": study_id,
        "include_pilots": include_pilots,
        "trials": len(kept),
        "participants": participant_counts(people),
        "excluded": excluded,
        "rules": rules_applied(rows, rules),
        "quality": quality_rows(rows, withdrawn, rules),
        "controllers": controllers_of(kept),
        "groups": groups,
        "per_participant": per_participant(kept),
        "participant_analysis": participant_analysis(kept, groups),
    }


QUALITY_COUNTS = ("stale", "late", "hidden", "unfocused", "unreported")
"""The tick counts of a trial's quality record (``app.live.input_health.TrialQuality``)."""


def quality_rows(
    trials: Iterable[Mapping[str, Any]], withdrawn: Iterable[str] = (), rules: ExclusionRules | None = None
) -> list[dict[str, Any]]:
    """One row per human trial with a quality record: trial_id, participant_id, plan_index,
    controller, practice, status, ticks, each count's share of the ticks (``<name>_share`` [-],
    None when not recorded), connections [-], the rules it fails, and ``excluded_by`` (the
    ``exclusion_reason``, None when it counts)."""
    gone = set(withdrawn)
    out = []
    for t in trials:
        quality = t.get("input_health")
        if t["participant_id"] == "sim" or not isinstance(quality, Mapping):
            continue
        failures = trial_failures(t, rules)
        row: dict[str, Any] = {
            "trial_id": t.get("id"),
            "participant_id": t["participant_id"],
            "plan_index": t.get("plan_index"),
            "controller": t.get("controller"),
            "practice": bool(t.get("practice")),
            "status": t.get("status"),
            "ticks": quality.get("ticks"),
        }
        for name in QUALITY_COUNTS:
            row[f"{name}_share"] = quality.get(f"{name}_share")
        connections = quality.get("connections")
        row["connections"] = len(connections) if isinstance(connections, list) else None
        row["failed"] = [f.rule for f in failures]
        row["excluded_by"] = exclusion_reason(t, gone, failures, OUTCOMES)
        out.append(row)
    return out


def rules_applied(trials: Iterable[Mapping[str, Any]], rules: ExclusionRules | None) -> dict[str, Any]:
    """The exclusion rules behind the results: ``applied`` ('given': ``in_force`` for every trial;
    'recorded': each trial's own), ``in_force`` (the given rules, or None), and ``recorded``: each
    distinct rule set the human trials were judged by live, with its number of trials."""
    recorded: dict[str, dict[str, Any]] = {}
    for t in trials:
        quality = t.get("input_health")
        if t["participant_id"] == "sim" or not isinstance(quality, Mapping):
            continue
        found = ExclusionRules.recorded(quality).model_dump()
        key = repr(sorted(found.items()))
        recorded.setdefault(key, {"rules": found, "trials": 0})["trials"] += 1
    return {
        "applied": "recorded" if rules is None else "given",
        "in_force": None if rules is None else rules.model_dump(),
        "recorded": list(recorded.values()),
    }

"""Results of stored trials: blocking rates with Wilson intervals, and paired controller comparisons.

Works on trial rows as the Store returns them (``participant_id``, ``study_id``, ``controller``,
``opponent_kind``, ``seed``, ``status``, ``practice``, ``outcome``). Only finished, measured
(non-practice) trials count. Blocking is ``blocked`` + ``collision``, as the paper counts it.

Pairs: two trials pair up when they share participant, study, opponent kind and start seed but
differ in controller (a participant's plan gives both controllers the same seeds; a simulated
study gives trial i of every cell the seed ``seed + i``). With at least one pair the controllers
are compared by the exact McNemar test on the pairs; with none, by Fisher's exact test on all
their trials.
"""

from __future__ import annotations

from collections import defaultdict
from collections.abc import Iterable, Mapping
from typing import Any

from app.race.players import CONTROLLERS, SIMULATED_OPPONENTS
from app.race.stats import fisher_exact, mcnemar_exact, wilson_interval
from app.race.study import PAPER_BLOCKING_RATE
from app.race.trial import OUTCOMES

BLOCKING_OUTCOMES = frozenset({"blocked", "collision"})
"""Outcomes the paper counts as a successful block."""

OPPONENT_ORDER = (*SIMULATED_OPPONENTS, "human")
"""Order of the opponent groups in the study chart (the paper's figure, then ours)."""


def measured(trials: Iterable[Mapping[str, Any]]) -> list[Mapping[str, Any]]:
    """The finished, non-practice trials with a known outcome."""
    return [
        t
        for t in trials
        if t.get("status") == "finished" and not t.get("practice") and t.get("outcome") in OUTCOMES
    ]


def cell(trials: Iterable[Mapping[str, Any]]) -> dict[str, Any]:
    """Counts and rates of a set of trials.

    Returns n, blocked, collision, overtaken, blocking (blocked + collision), blocking_rate with
    its 95 % Wilson interval ci_low..ci_high, and clean_rate (blocked alone); rates as fractions,
    None when n = 0.
    """
    trials = list(trials)
    n = len(trials)
    counts = {k: sum(1 for t in trials if t["outcome"] == k) for k in ("blocked", "collision", "overtaken")}
    blocking = counts["blocked"] + counts["collision"]
    low, high = wilson_interval(blocking, n)
    return {
        "n": n,
        **counts,
        "blocking": blocking,
        "blocking_rate": blocking / n if n else None,
        "ci_low": low if n else None,
        "ci_high": high if n else None,
        "clean_rate": counts["blocked"] / n if n else None,
    }


def _opponent_rank(kind: str) -> tuple[int, str]:
    return (OPPONENT_ORDER.index(kind), kind) if kind in OPPONENT_ORDER else (len(OPPONENT_ORDER), kind)


def _controller_rank(controller: str) -> tuple[int, str]:
    return (CONTROLLERS.index(controller), controller) if controller in CONTROLLERS else (9, controller)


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


def study_chart(trials: Iterable[Mapping[str, Any]]) -> list[dict[str, Any]]:
    """The whole study as the paper's result figure: per opponent kind, each controller's bar.

    Every group lists both controllers (conventional, then mixed) even without trials, with the
    blocking rate the paper reports where it reports one (``paper``, a fraction, else None).
    """
    by_kind: dict[str, dict[str, list]] = defaultdict(lambda: defaultdict(list))
    for t in measured(trials):
        by_kind[t["opponent_kind"]][t["controller"]].append(t)
    groups = []
    for kind in sorted(by_kind, key=_opponent_rank):
        controllers = sorted(set(CONTROLLERS) | set(by_kind[kind]), key=_controller_rank)
        bars = [
            {
                "controller": c,
                **cell(by_kind[kind].get(c, [])),
                "paper": PAPER_BLOCKING_RATE.get((kind, c)),
            }
            for c in controllers
        ]
        groups.append({"opponent": kind, "bars": bars})
    return groups


def pair_up(trials: Iterable[Mapping[str, Any]]) -> tuple[list[tuple[Mapping, Mapping]], list[Mapping]]:
    """(conventional, mixed) trial pairs of the same participant, study, opponent kind and seed.

    Several trials under one key pair in id order; the rest are returned as unpaired.
    """
    keyed: dict[tuple, dict[str, list]] = defaultdict(lambda: defaultdict(list))
    for t in trials:
        key = (t["participant_id"], t.get("study_id"), t["opponent_kind"], t["seed"])
        keyed[key][t["controller"]].append(t)
    pairs, unpaired = [], []
    for by_controller in keyed.values():
        first = sorted(by_controller.get("conventional", []), key=lambda t: t.get("id") or 0)
        second = sorted(by_controller.get("mixed", []), key=lambda t: t.get("id") or 0)
        k = min(len(first), len(second))
        pairs.extend(zip(first[:k], second[:k], strict=True))
        unpaired.extend(first[k:] + second[k:])
        for controller, rest in by_controller.items():
            if controller not in ("conventional", "mixed"):
                unpaired.extend(rest)
    return pairs, unpaired


def compare(trials: Iterable[Mapping[str, Any]]) -> dict[str, Any]:
    """Conventional vs mixed on these trials: McNemar on the pairs, else Fisher on all.

    Returns method ('mcnemar', 'fisher' or None when a controller has no trials), p_value, the
    pair table (pairs, both_blocked, only_conventional, only_mixed, neither), unpaired trials,
    and each controller's ``cell``.
    """
    trials = measured(trials)
    conventional = [t for t in trials if t["controller"] == "conventional"]
    mixed = [t for t in trials if t["controller"] == "mixed"]
    pairs, unpaired = pair_up(conventional + mixed)

    def blocks(t: Mapping) -> bool:
        return t["outcome"] in BLOCKING_OUTCOMES

    table = {
        "both_blocked": sum(1 for a, b in pairs if blocks(a) and blocks(b)),
        "only_conventional": sum(1 for a, b in pairs if blocks(a) and not blocks(b)),
        "only_mixed": sum(1 for a, b in pairs if blocks(b) and not blocks(a)),
        "neither": sum(1 for a, b in pairs if not blocks(a) and not blocks(b)),
    }
    first, second = cell(conventional), cell(mixed)
    if pairs:
        method = "mcnemar"
        p_value = mcnemar_exact(table["only_conventional"], table["only_mixed"])
    elif conventional and mixed:
        method = "fisher"
        p_value = fisher_exact(
            first["blocking"],
            first["n"] - first["blocking"],
            second["blocking"],
            second["n"] - second["blocking"],
        )
    else:
        method, p_value = None, None
    return {
        "method": method,
        "p_value": p_value,
        "pairs": len(pairs),
        **table,
        "unpaired": len(unpaired),
        "conventional": first,
        "mixed": second,
    }


def comparisons(trials: Iterable[Mapping[str, Any]]) -> list[dict[str, Any]]:
    """``compare`` for every opponent kind (humans pooled), then for each human participant."""
    trials = measured(trials)
    out = []
    kinds = sorted({t["opponent_kind"] for t in trials}, key=_opponent_rank)
    for kind in kinds:
        group = [t for t in trials if t["opponent_kind"] == kind]
        out.append({"group": kind, "opponent": kind, "participant_id": None, **compare(group)})
    people = sorted({t["participant_id"] for t in trials if t["opponent_kind"] == "human"})
    for person in people:
        group = [t for t in trials if t["participant_id"] == person and t["opponent_kind"] == "human"]
        out.append(
            {"group": f"human {person}", "opponent": "human", "participant_id": person, **compare(group)}
        )
    return out


def results(trials: Iterable[Mapping[str, Any]], *, study_id: int | None = None) -> dict[str, Any]:
    """Everything the dashboard's results view shows, from the stored trials.

    study_id: count only that study's simulated trials (human trials always count).
    """
    rows = [
        t for t in trials if study_id is None or t["participant_id"] != "sim" or t.get("study_id") == study_id
    ]
    kept = measured(rows)
    return {
        "study_id": study_id,
        "trials": len(kept),
        "per_participant": per_participant(kept),
        "chart": study_chart(kept),
        "comparisons": comparisons(kept),
    }

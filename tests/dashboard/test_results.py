"""The results module on hand-made trial rows, against counts and p-values worked out by hand."""

from __future__ import annotations

import itertools
import math

import pytest

from app.race.results import compare, pair_up, per_participant, results, study_chart

_ids = itertools.count(1)


def trial(
    participant="p01", controller="mixed", outcome="blocked", seed=1, *, opponent="human", **extra
) -> dict:
    row = {
        "id": next(_ids),
        "participant_id": participant,
        "study_id": None,
        "controller": controller,
        "opponent_kind": opponent,
        "seed": seed,
        "status": "finished",
        "practice": 0,
        "outcome": outcome,
    }
    row.update(extra)
    return row


def test_practice_aborted_and_running_trials_do_not_count():
    rows = [
        trial(outcome="blocked"),
        trial(outcome="overtaken", practice=1),
        trial(outcome=None, status="aborted"),
        trial(outcome=None, status="running"),
    ]
    (row,) = per_participant(rows)
    assert (row["n"], row["blocked"], row["overtaken"]) == (1, 1, 0)


def test_a_cell_counts_collisions_as_blocks_and_reports_the_clean_rate_apart():
    rows = (
        [trial(outcome="blocked")] * 5 + [trial(outcome="collision")] * 3 + [trial(outcome="overtaken")] * 2
    )
    (row,) = per_participant(rows)
    assert (row["n"], row["blocked"], row["collision"], row["overtaken"]) == (10, 5, 3, 2)
    assert row["blocking"] == 8 and row["blocking_rate"] == 0.8 and row["clean_rate"] == 0.5
    # Wilson 8 / 10, z = 1.96: centre (0.8 + 0.19207) / 1.38415, half 1.96 sqrt(0.016 + 0.0096037) / 1.38415
    z2 = 1.959963984540054**2
    centre = (0.8 + z2 / 20) / (1 + z2 / 10)
    half = math.sqrt(z2) * math.sqrt(0.8 * 0.2 / 10 + z2 / 400) / (1 + z2 / 10)
    assert row["ci_low"] == pytest.approx(centre - half) and row["ci_high"] == pytest.approx(centre + half)
    assert row["ci_low"] == pytest.approx(0.4902, abs=1e-4)
    assert row["ci_high"] == pytest.approx(0.9433, abs=1e-4)


def test_rows_are_per_participant_opponent_and_controller_humans_first():
    rows = [
        trial("sim", "mixed", opponent="level1", study_id=1),
        trial("p02", "mixed"),
        trial("p01", "mixed"),
        trial("p01", "conventional"),
        trial("sim", "conventional", opponent="level0", study_id=1),
    ]
    keys = [(r["participant_id"], r["opponent"], r["controller"]) for r in per_participant(rows)]
    assert keys == [
        ("p01", "human", "conventional"),
        ("p01", "human", "mixed"),
        ("p02", "human", "mixed"),
        ("sim", "level0", "conventional"),
        ("sim", "level1", "mixed"),
    ]


def test_chart_has_the_papers_groups_in_order_with_both_controllers():
    rows = [
        trial("p01", "mixed", "overtaken"),
        trial("sim", "mixed", opponent="random", study_id=1),
        trial("sim", "conventional", opponent="level0", study_id=1),
        trial("sim", "mixed", opponent="greedy", study_id=1),
    ]
    chart = study_chart(rows)
    assert [g["opponent"] for g in chart] == ["level0", "random", "greedy", "human"]
    for group in chart:
        assert [b["controller"] for b in group["bars"]] == ["conventional", "mixed"]
    random = next(g for g in chart if g["opponent"] == "random")["bars"]
    assert random[0]["n"] == 0 and random[0]["blocking_rate"] is None and random[0]["paper"] == 0.94
    assert random[1]["n"] == 1 and random[1]["blocking_rate"] == 1.0 and random[1]["paper"] == 0.965
    human = chart[-1]["bars"]
    assert human[1]["blocking_rate"] == 0.0 and human[1]["paper"] == 0.91
    greedy = next(g for g in chart if g["opponent"] == "greedy")["bars"]
    assert greedy[1]["paper"] is None


def test_pairs_need_the_same_participant_study_opponent_and_seed():
    a = trial("p01", "conventional", seed=5)
    b = trial("p01", "mixed", seed=5)
    c = trial("p02", "mixed", seed=5)  # another participant: no partner
    d = trial("sim", "conventional", seed=5, opponent="level0", study_id=1)
    e = trial("sim", "mixed", seed=5, opponent="level0", study_id=2)  # another study
    f = trial("p01", "conventional", seed=5)  # a second conventional trial at the seed
    pairs, unpaired = pair_up([a, b, c, d, e, f])
    assert [(x["id"], y["id"]) for x, y in pairs] == [(a["id"], b["id"])]
    assert sorted(t["id"] for t in unpaired) == sorted(t["id"] for t in (c, d, e, f))


def test_paired_trials_are_compared_by_mcnemar():
    rows = []
    # 12 pairs: 3 both blocked, 7 only mixed blocked, 1 only conventional blocked, 1 neither
    outcomes = [("blocked", "blocked")] * 3 + [("overtaken", "blocked")] * 7 + [("collision", "overtaken")]
    outcomes += [("overtaken", "overtaken")]
    for seed, (conventional, mixed) in enumerate(outcomes):
        rows += [trial("p01", "conventional", conventional, seed), trial("p01", "mixed", mixed, seed)]
    rows.append(trial("p01", "mixed", "blocked", 99))  # no partner
    result = compare(rows)
    assert result["method"] == "mcnemar" and result["pairs"] == 12 and result["unpaired"] == 1
    table = [result[k] for k in ("both_blocked", "only_conventional", "only_mixed", "neither")]
    assert table == [3, 1, 7, 1]
    # exact McNemar on 1 vs 7 discordant pairs: 2 (C(8,0) + C(8,1)) / 2^8 = 18 / 256
    assert result["p_value"] == pytest.approx(18 / 256)
    assert result["conventional"]["n"] == 12 and result["mixed"]["n"] == 13


def test_unpaired_trials_are_compared_by_fisher():
    # conventional 1 of 10 blocked, mixed 11 of 14: Fisher's two-sided p = 0.002759 (Wikipedia's example)
    rows = [trial("p01", "conventional", "blocked" if i < 1 else "overtaken", seed=i) for i in range(10)]
    rows += [trial("p01", "mixed", "blocked" if i < 11 else "overtaken", seed=100 + i) for i in range(14)]
    result = compare(rows)
    assert result["method"] == "fisher" and result["pairs"] == 0 and result["unpaired"] == 24
    assert result["p_value"] == pytest.approx(0.002759, abs=5e-7)


def test_one_controller_alone_has_no_test():
    result = compare([trial("p01", "mixed"), trial("p01", "mixed", seed=2)])
    assert result["method"] is None and result["p_value"] is None and result["mixed"]["n"] == 2


def test_groups_cover_each_opponent_the_humans_pooled_and_each_participant():
    rows = [
        trial("p01", "conventional", "overtaken", 1),
        trial("p01", "mixed", "blocked", 1),
        trial("p02", "conventional", "overtaken", 1),
        trial("p02", "mixed", "blocked", 1),
        trial("sim", "conventional", opponent="level1", seed=0, study_id=1),
        trial("sim", "mixed", opponent="level1", seed=0, study_id=1),
    ]
    data = results(rows)
    groups = {c["group"]: c for c in data["comparisons"]}
    assert list(groups) == ["level1", "human", "human p01", "human p02"]
    # pooled humans: two pairs, both discordant towards mixed: p = 2 * 1/4 = 0.5
    assert groups["human"]["pairs"] == 2 and groups["human"]["p_value"] == pytest.approx(0.5)
    assert groups["human p01"]["pairs"] == 1 and groups["human p01"]["p_value"] == 1.0
    assert data["trials"] == 6


def test_a_study_filter_keeps_human_trials_and_that_studys_simulations():
    rows = [
        trial("p01", "mixed"),
        trial("sim", "mixed", opponent="level0", study_id=1),
        trial("sim", "mixed", opponent="level2", study_id=2),
    ]
    data = results(rows, study_id=2)
    assert data["trials"] == 2
    assert [g["opponent"] for g in data["chart"]] == ["level2", "human"]

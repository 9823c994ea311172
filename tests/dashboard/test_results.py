"""The results module on hand-made trial rows, against counts and p-values worked out by hand."""

from __future__ import annotations

import itertools
import math

import pytest

from app.race.results import group_results, pair_up, per_participant, results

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


def blocking_test(group: dict, first: str = "conventional", second: str = "mixed") -> dict:
    return next(
        t
        for t in group["tests"]
        if t["metric"] == "blocking" and (t["first"], t["second"]) == (first, second)
    )


def test_groups_come_in_the_papers_order_with_both_controllers_and_its_rates():
    rows = [
        trial("p01", "mixed", "overtaken"),
        trial("sim", "mixed", opponent="random", study_id=1),
        trial("sim", "conventional", opponent="level0", study_id=1),
        trial("sim", "mixed", opponent="greedy", study_id=1),
    ]
    groups = group_results(rows)
    assert [g["group"] for g in groups] == ["level0", "random", "greedy", "human", "human p01"]
    for group in groups:
        assert [c["controller"] for c in group["cells"]] == ["conventional", "mixed"]
    random = groups[1]["cells"]
    assert (
        random[0]["n"] == 0 and random[0]["blocking_rate"] is None and random[0]["paper"]["blocking"] == 0.94
    )
    assert (
        random[1]["n"] == 1 and random[1]["blocking_rate"] == 1.0 and random[1]["paper"]["blocking"] == 0.965
    )
    assert random[1]["paper"]["overtake"] == pytest.approx(0.035)
    human = groups[3]["cells"]
    assert human[1]["blocking_rate"] == 0.0 and human[1]["paper"]["blocking"] == 0.91
    assert groups[2]["cells"][1]["paper"]["blocking"] is None  # greedy is ours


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
    group = group_results(rows)[0]
    result = blocking_test(group)
    assert result["method"] == "mcnemar" and result["pairs"] == 12 and result["unpaired"] == 1
    table = [result[k] for k in ("both", "only_first", "only_second", "neither")]
    assert table == [3, 1, 7, 1]
    # exact McNemar on 1 vs 7 discordant pairs: 2 (C(8,0) + C(8,1)) / 2^8 = 18 / 256
    assert result["p_value"] == pytest.approx(18 / 256)
    assert [c["n"] for c in group["cells"]] == [12, 13]


def test_unpaired_trials_are_compared_by_fisher():
    # conventional 1 of 10 blocked, mixed 11 of 14: Fisher's two-sided p = 0.002759 (Wikipedia's example)
    rows = [trial("p01", "conventional", "blocked" if i < 1 else "overtaken", seed=i) for i in range(10)]
    rows += [trial("p01", "mixed", "blocked" if i < 11 else "overtaken", seed=100 + i) for i in range(14)]
    result = blocking_test(group_results(rows)[0])
    assert result["method"] == "fisher" and result["pairs"] == 0 and result["unpaired"] == 24
    assert result["p_value"] == pytest.approx(0.002759, abs=5e-7)


def test_one_controller_alone_has_no_test():
    (pooled, person) = group_results([trial("p01", "mixed"), trial("p01", "mixed", seed=2)])
    assert pooled["tests"] == [] and pooled["cells"][1]["n"] == 2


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
    groups = {g["group"]: g for g in data["groups"]}
    assert list(groups) == ["level1", "human", "human p01", "human p02"]
    assert groups["human p02"]["participant_id"] == "p02" and groups["human"]["participant_id"] is None
    # pooled humans: two pairs, both discordant towards mixed: p = 2 * 1/4 = 0.5
    human = blocking_test(groups["human"])
    assert human["pairs"] == 2 and human["p_value"] == pytest.approx(0.5)
    one = blocking_test(groups["human p01"])
    assert one["pairs"] == 1 and one["p_value"] == 1.0
    assert data["trials"] == 6 and data["controllers"] == ["conventional", "mixed"]


def test_a_study_filter_keeps_human_trials_and_that_studys_simulations():
    rows = [
        trial("p01", "mixed"),
        trial("sim", "mixed", opponent="level0", study_id=1),
        trial("sim", "mixed", opponent="level2", study_id=2),
    ]
    data = results(rows, study_id=2)
    assert data["trials"] == 2
    assert [g["group"] for g in data["groups"]] == ["level2", "human", "human p01"]


def test_controllers_that_differ_only_in_collisions_differ_in_the_clean_rate():
    # 12 paired seeds against level 0: both controllers always block (the paper's count), but
    # conventional collides in 9 of them and mixed in 1 (seed 0, where conventional also collides)
    rows = []
    for seed in range(12):
        rows.append(
            trial("sim", "conventional", "collision" if seed < 9 else "blocked", seed, opponent="level0")
        )
        rows.append(trial("sim", "mixed", "collision" if seed == 0 else "blocked", seed, opponent="level0"))
    (group,) = group_results(rows)
    cells = {c["controller"]: c for c in group["cells"]}
    assert list(cells) == ["conventional", "mixed"]
    for name in cells:
        assert cells[name]["rates"]["blocking"]["rate"] == 1.0
    assert cells["conventional"]["rates"]["clean"]["count"] == 3
    assert cells["mixed"]["rates"]["clean"]["count"] == 11
    assert cells["conventional"]["rates"]["collision"]["rate"] == pytest.approx(9 / 12)
    assert cells["mixed"]["rates"]["overtake"]["rate"] == 0.0
    # Wilson 3 / 12 by hand: centre (0.25 + z^2/24) / (1 + z^2/12), half z sqrt(0.25 0.75/12 + z^2/576) / ...
    z2 = 1.959963984540054**2
    centre = (0.25 + z2 / 24) / (1 + z2 / 12)
    half = math.sqrt(z2) * math.sqrt(0.25 * 0.75 / 12 + z2 / 576) / (1 + z2 / 12)
    clean = cells["conventional"]["rates"]["clean"]
    assert (clean["ci_low"], clean["ci_high"]) == (pytest.approx(centre - half), pytest.approx(centre + half))
    assert cells["conventional"]["paper"] == {
        "blocking": 1.0,
        "clean": None,
        "collision": None,
        "overtake": 0.0,
    }
    tests = {t["metric"]: t for t in group["tests"]}
    assert tests["blocking"]["method"] == "mcnemar" and tests["blocking"]["p_value"] == 1.0
    clean_test = tests["clean"]
    assert (clean_test["first"], clean_test["second"], clean_test["pairs"]) == ("conventional", "mixed", 12)
    assert (
        clean_test["both"],
        clean_test["only_first"],
        clean_test["only_second"],
        clean_test["neither"],
    ) == (
        3,
        0,
        8,
        1,
    )
    # exact McNemar on 0 vs 8 discordant pairs: 2 / 2^8
    assert clean_test["p_value"] == pytest.approx(2 / 256)


def test_a_third_controller_is_compared_with_each_other_one():
    rows = []
    for seed in range(4):
        rows.append(trial("p01", "conventional", "collision", seed))
        rows.append(trial("p01", "mixed", "blocked", seed))
        rows.append(trial("p01", "safe", "overtaken" if seed == 0 else "blocked", seed))
    groups = {g["group"]: g for g in group_results(rows)}
    assert list(groups) == ["human", "human p01"]
    assert [c["controller"] for c in groups["human"]["cells"]] == ["conventional", "mixed", "safe"]
    pairs = [(t["first"], t["second"], t["metric"]) for t in groups["human"]["tests"]]
    assert pairs == [
        ("conventional", "mixed", "blocking"),
        ("conventional", "mixed", "clean"),
        ("conventional", "safe", "blocking"),
        ("conventional", "safe", "clean"),
        ("mixed", "safe", "blocking"),
        ("mixed", "safe", "clean"),
    ]
    mixed_safe = groups["human"]["tests"][4]
    assert (mixed_safe["only_first"], mixed_safe["only_second"], mixed_safe["pairs"]) == (1, 0, 4)
    assert mixed_safe["p_value"] == 1.0  # 1 vs 0 discordant: 2 * 1/2


def test_a_group_without_pairs_is_tested_by_fisher_on_the_clean_rate():
    # conventional 1 of 10 clean, mixed 11 of 14 (other seeds: no pair): Fisher two-sided 0.002759
    rows = [trial("p01", "conventional", "blocked" if i < 1 else "collision", seed=i) for i in range(10)]
    rows += [trial("p01", "mixed", "blocked" if i < 11 else "collision", seed=100 + i) for i in range(14)]
    clean = next(t for t in group_results(rows)[0]["tests"] if t["metric"] == "clean")
    assert clean["method"] == "fisher" and clean["pairs"] == 0 and clean["unpaired"] == 24
    assert clean["p_value"] == pytest.approx(0.002759, abs=5e-7)

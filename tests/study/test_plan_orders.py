"""Blocked and alternating plans, their block numbers and blocks_of, against hand-written orders."""

from collections import Counter

import pytest

from app.study.plans import blocks_of, make_plan

THREE = ("conventional", "mixed", "safe")


def shape(plan):
    return [(t["controller"][0], t["practice"], t["block"]) for t in plan["trials"]]


def test_one_block_per_controller_with_practice_opening_each():
    plan = make_plan(
        1, practice=1, trials_per_controller=2, seed=3, order="blocked", counterbalancing="williams"
    )
    c, m = "c", "m"
    # participant 1 starts with mixed (BA); every block: its practice trial, then its measured ones
    assert shape(plan) == [
        (m, True, 0),
        (m, False, 0),
        (m, False, 0),
        (c, True, 1),
        (c, False, 1),
        (c, False, 1),
    ]
    assert plan["first"] == "mixed" and plan["practice_count"] == 2
    assert plan["design"] == {
        "order": "blocked",
        "counterbalancing": "williams",
        "blocks_per_controller": 1,
        "row": ["mixed", "conventional"],
        "blocks": ["mixed", "conventional"],
    }
    assert [len(block) for block in blocks_of(plan["trials"])] == [3, 3]
    measured = {
        k: sorted(t["seed"] for t in plan["trials"] if not t["practice"] and t["controller"] == k)
        for k in ("mixed", "conventional")
    }
    assert measured["mixed"] == measured["conventional"]  # paired


def test_two_blocks_per_controller_repeat_the_row():
    plan = make_plan(0, practice=0, trials_per_controller=4, seed=0, order="blocked", blocks_per_controller=2)
    assert "".join(t["controller"][0] for t in plan["trials"]) == "ccmmccmm"
    assert [t["block"] for t in plan["trials"]] == [0, 0, 1, 1, 2, 2, 3, 3]
    assert plan["design"]["blocks"] == ["conventional", "mixed", "conventional", "mixed"]


def test_three_controllers_blocked_follow_the_williams_rows():
    firsts = []
    for n in range(6):
        plan = make_plan(
            n,
            practice=0,
            trials_per_controller=1,
            seed=0,
            controllers=THREE,
            order="blocked",
            counterbalancing="williams",
        )
        firsts.append("".join(t["controller"][0] for t in plan["trials"]))
    # rows 0 1 2 / 1 2 0 / 2 0 1 and their mirrors, c = conventional, m = mixed, s = safe
    assert firsts == ["cms", "msc", "scm", "smc", "csm", "mcs"]


def test_alternating_with_williams_orders_every_cycle_by_the_row():
    plan = make_plan(
        4, practice=2, trials_per_controller=2, seed=1, controllers=THREE, counterbalancing="williams"
    )
    # row 4 of the odd design is the mirror of row 1 (m s c): c s m
    assert "".join(t["controller"][0] for t in plan["trials"]) == "cs" + "csm" * 2
    assert [t["block"] for t in plan["trials"]] == list(range(8))  # a block per trial: the controller changes


def test_the_default_plan_numbers_each_trial_its_own_block():
    plan = make_plan(0, practice=3, trials_per_controller=2, seed=7)
    assert [t["block"] for t in plan["trials"]] == list(range(7))
    assert plan["design"]["order"] == "alternating" and plan["design"]["counterbalancing"] == "rotation"


def test_blocks_of_old_plans_run_by_controller_and_practice():
    old = [
        {"controller": "mixed", "practice": True},
        {"controller": "mixed", "practice": False},
        {"controller": "mixed", "practice": False},
        {"controller": "safe", "practice": False},
        {"controller": "mixed", "practice": False},
    ]
    assert [len(b) for b in blocks_of(old)] == [1, 2, 1, 1]
    assert blocks_of([]) == []


def test_blocks_that_do_not_split_evenly_are_refused():
    with pytest.raises(ValueError, match="^5 trials per controller cannot be split into 2 equal blocks$"):
        make_plan(0, practice=0, trials_per_controller=5, seed=0, order="blocked", blocks_per_controller=2)
    with pytest.raises(ValueError, match="unknown order 'random'"):
        make_plan(0, practice=0, trials_per_controller=5, seed=0, order="random")


def test_every_controller_meets_the_same_seeds_in_a_blocked_plan():
    plan = make_plan(
        2,
        practice=2,
        trials_per_controller=6,
        seed=5,
        controllers=THREE,
        order="blocked",
        blocks_per_controller=3,
        counterbalancing="williams",
    )
    measured = [t for t in plan["trials"] if not t["practice"]]
    assert Counter(t["controller"] for t in measured) == {c: 6 for c in THREE}
    seeds = {c: sorted(t["seed"] for t in measured if t["controller"] == c) for c in THREE}
    assert seeds["conventional"] == seeds["mixed"] == seeds["safe"]
    assert len(blocks_of(plan["trials"])) == 9 and all(len(b) == 4 for b in blocks_of(plan["trials"]))

"""Plans with the safe controller: rotated across participants, the same seeds for every controller."""

from __future__ import annotations

from collections import Counter

from app.server.plans import make_plan

THREE = ("conventional", "mixed", "safe")


def test_three_controllers_rotate_and_share_their_seeds():
    firsts = [
        make_plan(n, practice=1, trials_per_controller=4, seed=9, controllers=THREE)["first"]
        for n in range(6)
    ]
    assert firsts == [*THREE, *THREE]
    plan = make_plan(1, practice=3, trials_per_controller=4, seed=9, controllers=THREE)
    measured = [t for t in plan["trials"] if not t["practice"]]
    assert [t["controller"] for t in measured[:3]] == ["mixed", "safe", "conventional"]
    assert Counter(t["controller"] for t in measured) == {c: 4 for c in THREE}
    seeds = {c: sorted(t["seed"] for t in measured if t["controller"] == c) for c in THREE}
    assert seeds["conventional"] == seeds["mixed"] == seeds["safe"]  # paired
    assert [t["controller"] for t in plan["trials"] if t["practice"]] == ["mixed", "safe", "conventional"]


def test_the_default_plan_is_the_papers_two_controllers():
    plan = make_plan(0, practice=0, trials_per_controller=2, seed=0)
    assert {t["controller"] for t in plan["trials"]} == {"conventional", "mixed"} and plan[
        "first"
    ] == "conventional"

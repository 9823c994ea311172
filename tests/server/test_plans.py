"""The participants' plans: practice first, then counterbalanced, alternating, paired trials."""

import pytest

from app.study.plans import make_plan

CONVENTIONAL, MIXED = "conventional", "mixed"


def measured(plan: dict) -> list[dict]:
    return [trial for trial in plan["trials"] if not trial["practice"]]


@pytest.mark.parametrize("number", range(6))
def test_counterbalanced_alternating_and_paired(number):
    plan = make_plan(number, practice=3, trials_per_controller=10, seed=7)
    first, second = (CONVENTIONAL, MIXED) if number % 2 == 0 else (MIXED, CONVENTIONAL)
    assert plan["first"] == first
    trials = plan["trials"]
    assert len(trials) == 3 + 2 * 10
    assert [t["index"] for t in trials] == list(range(23))
    # practice first, alternating from the participant's first controller
    assert [t["practice"] for t in trials] == [True] * 3 + [False] * 20
    assert [t["controller"] for t in trials[:3]] == [first, second, first]
    # measured trials alternate ABAB... (even participants) or BABA... (odd ones)
    assert [t["controller"] for t in measured(plan)] == [first, second] * 10
    # both controllers meet the same 10 start seeds, each in its own order
    seeds = {c: [t["seed"] for t in measured(plan) if t["controller"] == c] for c in (first, second)}
    assert sorted(seeds[first]) == sorted(seeds[second]) and len(set(seeds[first])) == 10
    assert seeds[first] != seeds[second]
    practice_seeds = {t["seed"] for t in trials[:3]}
    assert not practice_seeds & set(seeds[first])
    assert all(isinstance(t["seed"], int) and 0 <= t["seed"] < 2**31 - 1 for t in trials)
    assert (plan["practice_count"], plan["trials_per_controller"], plan["seed"]) == (3, 10, 7)


def test_half_the_participants_start_with_each_controller():
    firsts = [make_plan(n, practice=0, trials_per_controller=2, seed=0)["first"] for n in range(10)]
    assert firsts.count(CONVENTIONAL) == firsts.count(MIXED) == 5
    assert [
        make_plan(n, practice=0, trials_per_controller=2, seed=0)["trials"][0]["controller"] for n in (0, 1)
    ] == [
        CONVENTIONAL,
        MIXED,
    ]


def test_a_plan_is_reproducible_and_its_own():
    plan = make_plan(4, practice=2, trials_per_controller=5, seed=11)
    assert make_plan(4, practice=2, trials_per_controller=5, seed=11) == plan
    other_number = make_plan(5, practice=2, trials_per_controller=5, seed=11)
    other_seed = make_plan(4, practice=2, trials_per_controller=5, seed=12)
    seeds = [t["seed"] for t in plan["trials"]]
    assert seeds != [t["seed"] for t in other_number["trials"]]
    assert seeds != [t["seed"] for t in other_seed["trials"]]


def test_pinned_plan():
    # Pinned behaviour: stored plans and published studies name these seeds, so a change of the
    # seed stream must be a decision. Regenerate by printing make_plan(0, practice=1,
    # trials_per_controller=2, seed=0) after such a decision.
    plan = make_plan(0, practice=1, trials_per_controller=2, seed=0)
    assert [(t["controller"], t["seed"], t["practice"]) for t in plan["trials"]] == PINNED


PINNED = [
    ("conventional", 661058651, True),
    ("conventional", 1826701614, False),
    ("mixed", 1367864806, False),
    ("conventional", 1367864806, False),
    ("mixed", 1826701614, False),
]


@pytest.mark.parametrize(
    "practice, trials_per_controller",
    [(-1, 5), (0, 0), (2, -3)],
)
def test_invalid_sizes_are_refused(practice, trials_per_controller):
    with pytest.raises(ValueError, match=r"^a plan needs practice >= 0 and trials_per_controller >= 1$"):
        make_plan(0, practice=practice, trials_per_controller=trials_per_controller, seed=0)


def test_no_practice_and_one_trial_each():
    plan = make_plan(1, practice=0, trials_per_controller=1, seed=3)
    assert [(t["controller"], t["practice"], t["index"]) for t in plan["trials"]] == [
        (MIXED, False, 0),
        (CONVENTIONAL, False, 1),
    ]
    assert plan["trials"][0]["seed"] == plan["trials"][1]["seed"]

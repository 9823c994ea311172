"""The protocol's primary test found in the participant-level results, and the registration budget."""

from __future__ import annotations

from app.race.results import results
from app.server.registration import RegistrationBudget
from app.storage.store import Store
from app.study.analysis import primary_result
from app.study.plans import make_plan
from app.study.protocol import Protocol


def test_the_primary_test_is_the_protocols_and_judged_at_its_alpha(tmp_path):
    # 6 participants, 2 trials per controller: mixed blocks every trial, conventional none, so every
    # difference (mixed - conventional) is +1: the exact two-sided Wilcoxon p is 2 / 2^6 = 0.03125
    with Store(tmp_path / "s.db") as store:
        for number in range(6):
            plan = make_plan(number, practice=0, trials_per_controller=2, seed=number)
            store.create_participant(f"p{number}", plan=plan)
            for item in plan["trials"]:
                trial_id = store.start_trial(
                    participant_id=f"p{number}",
                    plan_index=item["index"],
                    practice=False,
                    controller=item["controller"],
                    opponent_kind="human",
                    seed=item["seed"],
                    settings={},
                    code_version="test",
                    input_source="browser",
                )
                outcome = "blocked" if item["controller"] == "mixed" else "overtaken"
                store.finish_trial(
                    trial_id,
                    outcome=outcome,
                    time_s=20.0,
                    final_gap=1.0,
                    lateness=None,
                    input_health=None,
                    mpc=None,
                )
        store.flush()
        data = results(store.list_trials(), participants=store.list_participants())
    version = {"version": 3, "sha256": "ab" * 32, "name": "n", "frozen_at": "2026-01-01T00:00:00+00:00"}
    protocol = Protocol(controllers=["conventional", "mixed"], primary_outcome="clean")
    primary = primary_result(protocol, version, data["participant_analysis"])
    assert primary["test"]["method"] == "wilcoxon_signed_rank" and primary["test"]["metric"] == "clean"
    assert primary["test"]["p_value"] == 0.03125 and primary["significant"] is True
    assert (primary["version"], primary["comparison"]) == (3, ["conventional", "mixed"])
    strict = Protocol(controllers=["mixed", "conventional"], alpha=0.01, analysis="sign_test")
    judged = primary_result(strict, None, data["participant_analysis"])
    assert judged["test"]["method"] == "sign_test" and judged["test"]["p_value"] == 0.03125  # 2 / 2^6
    assert judged["significant"] is False and judged["comparison"] == ["mixed", "conventional"]
    safe = Protocol(controllers=["conventional", "safe"])
    assert primary_result(safe, None, data["participant_analysis"])["test"] is None  # no such data yet


def test_the_registration_budget_refuses_past_its_burst():
    budget = RegistrationBudget(per_minute=60.0, burst=3)
    assert [budget.take() for _ in range(4)] == [True, True, True, False]
    budget._at -= 2.0  # two seconds later: 2 more at 1 a second
    assert [budget.take() for _ in range(3)] == [True, True, False]

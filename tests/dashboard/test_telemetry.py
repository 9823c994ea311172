"""Re-running a simulated trial's telemetry: the same race as the study stored, or a clear 'no'."""

from __future__ import annotations

import pytest

from app.race.players import Workshop
from app.race.study import run_one
from app.race.telemetry import Recomputer, can_recompute
from controllers.config import Settings


def stored(opponent: str, controller: str, seed: int, settings: Settings) -> dict:
    """A trial row as StudySink stores it, from an independent run."""
    summary = run_one(Workshop(settings), opponent, controller, seed)
    return {
        "id": 1,
        "participant_id": "sim",
        "opponent_kind": opponent,
        "controller": controller,
        "seed": seed,
        "settings": settings.to_dict(),
        "outcome": summary["outcome"],
        "time_s": summary["time_s"],
        "final_gap": summary["final_gap"],
        "steps": summary["steps"],
        "decision_count": summary["decisions"],
    }


def test_a_rerun_reproduces_the_stored_trial_and_its_rows():
    settings = Settings().with_overrides(["opponent.v_max=0.65"])
    trial = stored("greedy", "mixed", 4, settings)
    rerun = Recomputer().recompute(trial)
    assert rerun.reproduced and rerun.outcome == trial["outcome"]
    assert len(rerun.ticks) == trial["steps"] and len(rerun.decisions) == trial["decision_count"]
    assert [t["step"] for t in rerun.ticks] == list(range(trial["steps"]))
    assert rerun.ticks[-1]["t"] == pytest.approx(trial["time_s"])
    assert rerun.ticks[-1]["ego_x"] - rerun.ticks[-1]["opponent_x"] == trial["final_gap"]
    assert all(t["steering"] is None and t["opponent_mpc_status"] for t in rerun.ticks)
    first = rerun.decisions[0]
    assert first["step"] == 0 and first["belief"] == [1 / 3] * 3 and len(first["predicted"]) == 3
    assert max(t["opponent_v"] for t in rerun.ticks) <= 0.65 + 1e-9  # the stored settings were used


def test_a_rerun_that_differs_from_the_stored_result_says_so():
    trial = stored("level0", "conventional", 2, Settings())
    recomputer = Recomputer()
    assert recomputer.recompute(trial).reproduced
    assert not recomputer.recompute({**trial, "final_gap": trial["final_gap"] + 1e-6}).reproduced
    other = "overtaken" if trial["outcome"] != "overtaken" else "blocked"
    assert not recomputer.recompute({**trial, "outcome": other}).reproduced


def test_only_simulated_trials_can_be_rerun():
    human = {"id": 3, "opponent_kind": "human", "settings": {}, "controller": "mixed", "seed": 1}
    assert not can_recompute(human)
    with pytest.raises(ValueError, match="not a simulated trial"):
        Recomputer().recompute(human)

"""A trial's summary: its digest when it ends early, its MPC counters per trial and its wall times
(the outcome tests themselves are in ``test_trial.py``)."""

from __future__ import annotations

import time

import pytest

from app.race.players import Workshop, parse_opponent
from app.race.trial import Trial
from controllers.config import Settings
from controllers.players import Action
from tests.race.test_trial import _exact_start, _independent_digest

SETTINGS = Settings()


class Constant:
    """A driver with a constant command and no tracker."""

    kind = "constant"

    def __init__(self, v: float):
        self.v = v

    def reset(self, seed: int) -> None:
        pass

    def act(self, observation) -> Action:
        return Action(self.v, 0.0)


def test_the_digest_of_a_trial_that_ends_early_covers_only_its_steps():
    # 1 m behind, 0.125 m per step faster: level after 8 steps, ahead after the 9th (of 300)
    s = _exact_start(1.0, 2.2)
    trial = Trial(s, ego=Constant(0.625), opponent=Constant(1.25), seed=0)
    start, records = (trial.ego, trial.opponent), []
    result = trial.run(on_step=records.append)
    assert result.outcome == "overtaken" and result.steps == 9 < s.trial_steps
    assert result.digest == trial.digest() == _independent_digest(start, records)


def test_a_summary_before_the_outcome_is_refused():
    trial = Trial(_exact_start(1.0, 2.2), ego=Constant(0.625), opponent=Constant(1.25), seed=0)
    trial.step()
    with pytest.raises(RuntimeError, match=r"^the trial is not finished$"):
        trial.result()


def test_the_mpc_counters_are_each_trials_own():
    # A workshop's trackers live on from trial to trial; each summary counts its own trial's
    # solves: one per step for the ego and for the level-0 opponent, none failed.
    s = SETTINGS.with_overrides(["trial.duration_s=0.6"])
    workshop = Workshop(s)
    ego, opponent = workshop.ego("mixed"), workshop.opponent(parse_opponent("level0"))
    for seed in (1, 1):
        started = time.perf_counter()
        result = Trial(s, ego=ego, opponent=opponent, seed=seed).run()
        elapsed = time.perf_counter() - started
        assert result.outcome == "blocked" and result.steps == 3
        counts = {"solves": 3, "failures": 0, "fallback_shift": 0, "fallback_stop": 0}
        assert result.mpc == {"ego": counts, "opponent": counts}
        # the wall times: the whole trial's, and the one decision's (at step 0) inside it
        assert 0 < result.wall_s <= elapsed
        assert len(result.decision_s) == 1 and 0 < result.decision_s[0] < result.wall_s

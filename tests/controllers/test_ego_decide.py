"""The ego's decision rules that the reference's default settings cannot tell apart: the belief
window when it is shorter or longer than the decision period, the first decision of a fresh
controller at any step, and what the controller says about itself."""

from __future__ import annotations

import numpy as np
import pytest

from app.race.players import Workshop, parse_opponent
from app.race.trial import Trial, initial_states
from controllers.config import Settings
from controllers.ego import EgoController
from controllers.players import Observation

SETTINGS = Settings()


def decisions_and_path(settings: Settings, steps: int):
    """The ego's decisions and the opponent's positions at steps 0..steps of a level-1 trial."""
    workshop = Workshop(settings)
    opponent = workshop.opponent(parse_opponent("level1"))
    trial = Trial(settings, ego=workshop.ego("mixed"), opponent=opponent, seed=4)
    path, decisions = [(trial.opponent.x, trial.opponent.y)], []
    for _ in range(steps):
        record = trial.step()
        if record.ego_action.decision is not None:
            decisions.append(record.ego_action.decision)
        path.append((record.opponent.x, record.opponent.y))
    assert trial.outcome is None
    return decisions, np.array(path)


@pytest.mark.parametrize(
    "overrides, compared",
    [
        (["belief.window_steps=3"], 3),  # a window shorter than the 5 steps between decisions
        (["belief.window_steps=8"], 5),  # longer: only the 5 steps since the last decision
        (["belief.window_steps=8", "decision.period_s=0.6"], 3),  # 3 steps between decisions
    ],
)
def test_the_belief_compares_the_last_window_steps_since_the_previous_decision(overrides, compared):
    settings = SETTINGS.with_overrides(overrides)
    period = settings.decision_steps
    decisions, path = decisions_and_path(settings, 3 * period)
    assert [d.step for d in decisions] == [0, period, 2 * period]
    assert decisions[0].distances is None
    for decision in decisions:  # the step's time; no safety filter in the mixed controller
        assert decision.time_s == pytest.approx(decision.step * settings.trial.dt, abs=1e-12)
        assert (decision.clearance, decision.filtered, decision.giving_way) == (None, False, False)
    for previous, decision in zip(decisions, decisions[1:], strict=False):
        k = decision.step
        real = path[k - compared : k]  # the opponent at steps k - compared .. k - 1
        # predicted for those steps by the previous decision: its offsets (step - previous step)
        predicted = previous.game.opponent_predictions()[:, k - compared - previous.step : k - previous.step]
        want = [sum(np.hypot(*(p - r)) for p, r in zip(level, real, strict=True)) for level in predicted]
        assert np.allclose(decision.distances, want, rtol=0, atol=1e-12)


def test_a_fresh_controller_decides_at_its_first_step_whatever_the_step():
    ego = Workshop(SETTINGS).ego("mixed")
    own, other = initial_states(SETTINGS, 2)
    action = ego.act(Observation(3, 0.6, own, other, np.array([[other.x, other.y]] * 4)))
    assert action.decision is not None and action.decision.step == 3 and action.decision.distances is None


def test_the_controller_names_its_kind_and_refuses_safety_without_mixing():
    workshop = Workshop(SETTINGS)
    assert [workshop.ego(k).kind for k in ("conventional", "mixed", "safe")] == [
        "conventional",
        "mixed",
        "safe",
    ]
    assert workshop.ego("safe").safety and workshop.ego("safe").mixing
    with pytest.raises(ValueError, match=r"^the safe controller mixes: safety=True needs mixing=True$"):
        EgoController(SETTINGS, mixing=False, safety=True, tracker=workshop.tracker("ego"))

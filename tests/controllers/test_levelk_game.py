"""The level-K game's views of its candidates, checked against the independent reference
(``tests/reference/decision.py``, which solves every quintic on its own)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from controllers.config import RewardWeights, Settings
from controllers.kinematics import RobotState
from controllers.levelk import GameModel, solve_levels
from controllers.trajectories import CandidateLibrary
from tests.reference import decision as reference
from tests.reference.rewards import opponent_reward

SETTINGS = Settings()


@pytest.fixture(scope="module")
def model() -> GameModel:
    return GameModel(CandidateLibrary(SETTINGS.trajectory, SETTINGS.trial.dt), SETTINGS)


# A turning, accelerating ego and an opponent behind it on another lane, so that the two robots'
# candidates differ in every coordinate.
EGO = RobotState(0.4, 1.3, 0.2, 0.45, 0.3, 0.02)
OPPONENT = RobotState(-0.5, 1.9, -0.1, 0.55, -0.2, -0.03)


def test_candidate_positions_of_both_robots_are_the_references_candidates(model):
    game = model.play(EGO, OPPONENT)
    for robot, state, v_max in (
        ("ego", EGO, reference.V_MAX_EGO),
        ("opponent", OPPONENT, reference.V_MAX_OPPONENT),
    ):
        want = np.array(reference.candidates(state.as_list(), v_max))
        got = game.candidate_positions(robot)
        assert got.shape == want.shape == (9, reference.POINTS, 2)
        assert np.allclose(got, want, rtol=0, atol=1e-9), robot
        some = game.trajectories(robot, [7, 2])
        assert np.allclose([t.points() for t in some], want[[7, 2]], rtol=0, atol=1e-9), robot
    for level, choice in enumerate(game.opponent_choice):
        want = reference.candidates(OPPONENT.as_list(), reference.V_MAX_OPPONENT)[choice]
        assert np.allclose(game.opponent_trajectory(level).points(), want, rtol=0, atol=1e-9)
    with pytest.raises(KeyError, match="Opponent"):
        game.trajectories("Opponent", [0])


def test_rewards_on_different_1e9_grid_points_are_not_ties_anywhere_on_the_grid():
    # The tie rule (controllers/README.md): rewards are equal when np.round(R, 9) makes them
    # equal. 0.2500000003 and 0.2500000007 round to 0.25 and 0.250000001: not a tie, the larger
    # wins. Their grid cells, not their distance, decide, so this holds however large R is.
    low, high = 0.2500000003, 0.2500000007
    assert round(low, 9) != round(high, 9)
    r = np.zeros((4, 4))
    r[:3, 3] = [low, high, 0.0]  # against the standing ego, the opponent's level 0 takes row 1
    r[3, :3] = [high, low, 1.0]  # against the standing opponent, the ego's level 0 takes column 1
    opponent, ego = solve_levels(r)
    assert (opponent[0], ego[0]) == (1, 1)
    # and values that do round alike tie, going to the lowest index
    r[:3, 3] = [0.2500000001, 0.2500000004, 0.0]
    r[3, :3] = [0.2500000004, 0.2500000001, 1.0]
    opponent, ego = solve_levels(r)
    assert (opponent[0], ego[0]) == (0, 0)


@pytest.mark.parametrize("compiled", ["auto", "no"])
def test_integer_weights_give_the_plain_formulas_rewards(compiled):
    # Settings built in code may hold ints (RewardWeights(block=2, track_width=1)); the game,
    # in C or numpy, must read them as the numbers they are (an int read as a double is ~5e-324:
    # a cap of t_w = 1 m would then cap every gap at nothing).
    weights = RewardWeights(block=2, track_width=1)
    s = dataclasses.replace(SETTINGS, reward=weights)
    model = GameModel(CandidateLibrary(s.trajectory, s.trial.dt), s, compiled=compiled)
    game = model.play(EGO, OPPONENT)
    ego = np.array(reference.candidates(EGO.as_list(), reference.V_MAX_EGO))
    opponent = np.array(reference.candidates(OPPONENT.as_list(), reference.V_MAX_OPPONENT))
    # (N_t, C) columns of x and y, one per candidate
    plain = opponent_reward(opponent[:, :, 0].T, opponent[:, :, 1].T, ego[:, :, 0].T, ego[:, :, 1].T, weights)
    assert np.allclose(game.reward, plain, rtol=0, atol=1e-9)

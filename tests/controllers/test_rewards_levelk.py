"""Reward terms by hand, the level-K choices of constructed games, and the tie rules."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from controllers.config import RewardWeights, Settings
from controllers.kinematics import RobotState
from controllers.levelk import GameModel, play, solve_levels
from controllers.trajectories import CandidateLibrary
from tests.reference.rewards import opponent_reward, reward_terms
from tests.support.candidates import grid_candidates


def test_reward_terms_by_hand():
    # 3 samples; opponent candidate 0 moves 0, 1, 2 m; ego candidate 0 at 5, 5, 5 m
    xo = np.array([[0.0], [1.0], [2.0]])
    yo = np.array([[1.0], [1.0], [1.0]])
    xe = np.array([[5.0], [5.0], [5.0]])
    ye = np.array([[1.1], [1.5], [0.0]])
    pos, rel, block = reward_terms(xo, yo, xe, ye, track_width=0.3)
    assert pos[0, 0] == 0 + 1 + 2
    assert rel[0, 0] == (0 - 5) + (1 - 5) + (2 - 5)
    assert np.isclose(block[0, 0], 0.1 + 0.3 + 0.3)
    total = opponent_reward(xo, yo, xe, ye, RewardWeights())
    assert np.isclose(total[0, 0], 1 * 3 + 0.5 * -12 + 1 * 0.7)


WEIGHTS = ["reward.position=0.8", "reward.relative=0.3", "reward.block=2.0", "reward.track_width=0.25"]


@pytest.mark.parametrize("compiled", ["no", "auto"])
@pytest.mark.parametrize("overrides", [[], WEIGHTS], ids=["paper", "other-weights"])
def test_fast_reward_matrix_equals_the_plain_formula(compiled, overrides):
    s = Settings().with_overrides(overrides)
    lib = CandidateLibrary(s.trajectory, s.trial.dt)
    model = GameModel(lib, s, compiled=compiled)
    rng = np.random.default_rng(1)
    for _ in range(20):
        e = RobotState(
            rng.uniform(-1, 1),
            rng.uniform(0.7, 2.3),
            rng.uniform(-0.5, 0.5),
            rng.uniform(0, 0.6),
            rng.uniform(-1, 1),
            rng.uniform(-0.5, 0.5),
        )
        o = RobotState(
            e.x - rng.uniform(0.3, 2),
            rng.uniform(0.7, 2.3),
            rng.uniform(-0.5, 0.5),
            rng.uniform(0, 0.61),
            rng.uniform(-1, 1),
            rng.uniform(-0.5, 0.5),
        )
        game = play(model, ego=e, opponent=o)
        ex, ey = grid_candidates(lib, e, v_max=0.6)
        ox, oy = grid_candidates(lib, o, v_max=0.61)
        plain = opponent_reward(ox[0], oy[0], ex[0], ey[0], s.reward)
        assert np.allclose(game.reward, plain, atol=1e-9)
        # stationary columns: ego still at its position, opponent still at its position
        still_e = (np.full((25, 1), e.x), np.full((25, 1), e.y))
        still_o = (np.full((25, 1), o.x), np.full((25, 1), o.y))
        opp0 = int(np.argmax(np.round(opponent_reward(ox[0], oy[0], *still_e, s.reward)[:, 0], 9)))
        ego0 = int(np.argmin(np.round(opponent_reward(*still_o, ex[0], ey[0], s.reward)[0], 9)))
        assert game.opponent_choice[0] == opp0 and game.ego_choice[0] == ego0
        # the whole matrix, its stationary row and column too: R^o against a standing robot
        full = model.reward_matrix(model.feature_vector(e, o))
        assert np.allclose(full[:9, 9], opponent_reward(ox[0], oy[0], *still_e, s.reward)[:, 0], atol=1e-9)
        assert np.allclose(full[9, :9], opponent_reward(*still_o, ex[0], ey[0], s.reward)[0], atol=1e-9)
        assert np.isclose(full[9, 9], opponent_reward(*still_o, *still_e, s.reward)[0, 0], atol=1e-9)


def test_solve_levels_on_a_constructed_matrix():
    # 3 candidates + stationary; the opponent maximises rows, the ego minimises columns.
    r = np.array(
        [
            [5.0, 1.0, 2.0, 0.0],
            [3.0, 4.0, 0.0, 9.0],  # opponent level 0: row 1 (9 against the stationary ego)
            [0.0, 6.0, 7.0, 1.0],
            [2.0, 8.0, 3.0, 0.0],  # ego level 0: column 0 (2 is the smallest R^o vs the still opponent)
        ]
    )
    opponent, ego = solve_levels(r)
    # opp0 = 1; ego0 = 0; opp1 = argmax col 0 = 0; ego1 = argmin row opp0=1 -> col 2;
    # opp2 = argmax col ego1=2 -> row 2; ego2 = argmin row opp1=0 -> col 1; ego3 = argmin row opp2=2 -> col 0
    assert opponent == (1, 0, 2)
    assert ego == (0, 2, 1, 0)


def test_ties_go_to_the_lowest_index():
    r = np.zeros((4, 4))
    assert solve_levels(r) == ((0, 0, 0), (0, 0, 0, 0))
    r = np.array([[1.0, 1.0, 0.0, 2.0], [0.0, 0.0, 0.0, 2.0], [1.0, 1.0, 1.0, 1.0], [0.5, 0.5, 0.9, 0]])
    opponent, ego = solve_levels(r)
    assert opponent[0] == 0  # rows 0 and 1 tie at 2 vs the stationary ego
    assert ego[0] == 0  # columns 0 and 1 tie at 0.5
    # differences below 1e-9 m count as ties
    r2 = r.copy()
    r2[1, 3] += 1e-12
    assert solve_levels(r2)[0][0] == 0


def test_a_level0_opponent_behind_on_the_left_heads_away_from_the_ego():
    s = Settings()
    model = GameModel(CandidateLibrary(s.trajectory, s.trial.dt), s)
    ego = RobotState(0.0, 1.5, 0.0, 0.5)
    opponent = RobotState(-1.0, 1.0, 0.0, 0.5)
    game = play(model, ego=ego, opponent=opponent)
    lib = model.library
    # Level 0 opponent sees a still ego: it accelerates (most progress) and keeps >= t_w lateral gap.
    assert lib.grid_acceleration[game.opponent_choice[0]] == 0.05
    assert abs(lib.grid_target[game.opponent_choice[0]] - 1.5) >= 0.5
    # The level-1 ego answers the level-0 opponent by moving onto its lateral target (blocking).
    assert lib.grid_target[game.ego_choice[1]] == lib.grid_target[game.opponent_choice[0]]


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 10_000))
def test_choices_are_best_responses(seed):
    rng = np.random.default_rng(seed)
    r = np.round(rng.normal(size=(10, 10)), 3)
    opponent, ego = solve_levels(r)
    for k in range(1, 3):
        assert r[opponent[k], ego[k - 1]] == r[:9, ego[k - 1]].max()
    for k in range(1, 4):
        assert r[opponent[k - 1], ego[k]] == r[opponent[k - 1], :9].min()

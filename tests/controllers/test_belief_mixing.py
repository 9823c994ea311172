"""Belief update (eq. 10), its tie rule, and Alg. 1's P_c sequence."""

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from controllers.belief import (
    best_matches,
    estimated_level,
    initial_belief,
    least_likely_level,
    match_distances,
    update_belief,
)
from controllers.config import BeliefConfig, MixingConfig
from controllers.kinematics import RobotState
from controllers.mixing import mix, update_potential
from controllers.trajectories import CandidateLibrary, TrajectoryConfig

CFG = BeliefConfig()


def test_match_distance_is_a_sum_of_point_distances():
    real = np.array([[0.0, 0.0], [1.0, 0.0]])
    predicted = np.array([[[0.0, 0.0], [1.0, 0.0]], [[3.0, 4.0], [1.0, 1.0]], [[0.0, 1.0], [1.0, 0.0]]])
    assert np.allclose(match_distances(real, predicted), [0.0, 5.0 + 1.0, 1.0])


def test_update_by_hand():
    p = initial_belief()
    p = update_belief(p, np.array([0.3, 0.1, 0.2]), CFG)  # level 1 matches: (1/3, 1/3+0.5, 1/3) / 1.5
    assert np.allclose(p, [2 / 9, 5 / 9, 2 / 9])
    p = update_belief(p, np.array([0.0, 0.0, 1.0]), CFG)  # 0 and 1 tie: both +0.5, / 2
    assert np.allclose(p, [(2 / 9 + 0.5) / 2, (5 / 9 + 0.5) / 2, (2 / 9) / 2])


def test_best_matches_include_the_tolerance_edge():
    assert best_matches(np.array([1.0, 2.0, 3.0]), 0.0).tolist() == [True, False, False]
    assert best_matches(np.array([0.0, 1e-9, 2e-9]), 1e-9).tolist() == [True, True, False]
    assert best_matches(np.array([0.5, 0.5, 0.7]), 0.0).tolist() == [True, True, False]


def test_all_three_tied_leaves_the_belief_unchanged():
    p = np.array([0.2, 0.5, 0.3])
    assert np.array_equal(update_belief(p, np.array([1.0, 1.0, 1.0 + 1e-12]), CFG), p)


def test_level_ties_go_low():
    assert estimated_level(initial_belief()) == 0
    assert least_likely_level(initial_belief(), 0) == 1
    assert least_likely_level(np.array([0.2, 0.6, 0.2]), 1) == 0
    assert least_likely_level(np.array([0.5, 0.3, 0.2]), 0) == 2


@settings(max_examples=100, deadline=None)
@given(st.lists(st.lists(st.floats(0, 10), min_size=3, max_size=3), min_size=1, max_size=20))
def test_belief_stays_a_distribution(observations):
    p = initial_belief()
    for d in observations:
        p = update_belief(p, np.array(d), CFG)
        assert np.all(p >= 0) and np.isclose(p.sum(), 1.0)


def test_potential_sequence_of_algorithm_1():
    cfg = MixingConfig()
    pc, seen = 0.0, []
    for changed in [False, False, False, False, False, True, False, False]:
        pc = update_potential(pc, level_changed=changed, config=cfg)
        seen.append(round(pc, 12))
    assert seen == [0.05, 0.1, 0.15, 0.2, 0.2, 0.0, 0.05, 0.1]


@settings(max_examples=50, deadline=None)
@given(st.floats(0, 0.2), st.floats(0.65, 2.35), st.floats(0.65, 2.35))
def test_mixed_reference_lies_between_best_and_fail_safe(pc, y1, y2):
    lib = CandidateLibrary(TrajectoryConfig(lateral_targets=(y1, y2)), 0.2)
    state = RobotState(0.0, 1.5, 0.0, 0.5)
    best = lib.single(state, v_max=0.6, acceleration=0.05, target=y1)
    fail = lib.single(state, v_max=0.6, acceleration=-0.05, target=y2)
    mixed = mix(best, fail, pc)
    for a, b, m in ((best.x, fail.x, mixed.x), (best.y, fail.y, mixed.y)):
        low, high = np.minimum(a, b), np.maximum(a, b)
        assert np.all(m >= low - 1e-12) and np.all(m <= high + 1e-12)
    assert np.allclose(mixed.points(), (1 - pc) * best.points() + pc * fail.points())

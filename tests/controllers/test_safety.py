"""The safe controller's clearance filter, escape and give-way rule, and its closed loop."""

from __future__ import annotations

import numpy as np
import pytest

from app.race.players import Workshop, parse_opponent
from app.race.trial import Trial
from app.race.world import footprints_overlap
from controllers.config import SafetyConfig, Settings
from controllers.ego import EgoController
from controllers.kinematics import RobotState
from controllers.safety import (
    bumper_gap,
    clearance_field,
    clearances,
    constant_velocity_path,
    escape_trajectory,
    footprint_reach,
    give_way_gap,
    safe_reply,
    state_on,
)
from controllers.trajectories import CandidateLibrary, Trajectory


def test_clearance_is_the_separating_axis_gap_by_hand():
    # one ego path of two instants (heading 0) against two predictions (heading 0); size 0.3
    ego = np.array([[[0.0, 0.0], [1.0, 0.0]]])
    opponent = np.array(
        [
            [[-0.5, 0.1], [0.6, 0.1]],  # gaps: max(0.5, 0.1) - 0.3 = 0.2; max(0.4, 0.1) - 0.3 = 0.1
            [[0.0, 0.45], [1.0, 0.45]],  # max(0, 0.45) - 0.3 = 0.15 at both instants
        ]
    )
    assert clearances(ego, opponent, 0.3) == pytest.approx([0.1])
    # every instant against every prediction: (K, P, n)
    assert clearance_field(ego, opponent, 0.3) == pytest.approx(np.array([[[0.2, 0.1], [0.15, 0.15]]]))
    # an opponent moving at 45 degrees, 0.6 m behind and below: along its own heading the centres
    # are 0.6 sqrt(2) apart, its half side is 0.15 and the ego's square spans 0.15 sqrt(2) there
    # (better than the track's axes: 0.6 - 0.15 - 0.15 sqrt(2)); the second instant is farther
    diagonal = np.array([[[-0.6, -0.6], [-0.5, -0.5]]])
    assert clearances(ego, diagonal, 0.3)[0] == pytest.approx(0.6 * np.sqrt(2) - 0.15 - 0.15 * np.sqrt(2))
    overlapping = np.array([[[0.1, 0.1], [1.1, 0.1]]])
    assert clearances(ego, overlapping, 0.3)[0] == pytest.approx(-0.2)  # max(0.1, 0.1) - 0.3


def test_clearance_is_positive_exactly_when_the_world_sees_no_overlap():
    # the race judges collisions with its own corner-projection test (app.race.world)
    rng = np.random.default_rng(7)

    def path(x, y, theta):  # two instants 1 um apart along the heading: the heading is theta
        return np.array([[[x, y], [x + 1e-6 * np.cos(theta), y + 1e-6 * np.sin(theta)]]])

    for _ in range(300):
        (ax, ay, bx, by), (ta, tb) = rng.uniform(-0.4, 0.4, 4), rng.uniform(-1.2, 1.2, 2)
        gap = clearances(path(ax, ay, ta), path(bx, by, tb), 0.3)[0]
        overlap = footprints_overlap(RobotState(ax, ay, ta), RobotState(bx, by, tb), 0.3)
        if abs(gap) > 1e-5:
            assert (gap < 0) == overlap


def test_safe_reply_takes_the_best_safe_candidate_with_lowest_index_ties():
    row = np.array([1.0, 0.5, 0.5, 0.2])  # the ego minimises R^o
    clearance = np.array([1.0, 1.0, 1.0, -1.0])
    assert safe_reply(row, np.array([True, True, True, True]), clearance) == 3
    assert safe_reply(row, clearance > 0, clearance) == 1  # 3 unsafe; 1 and 2 tie: lowest index
    none_safe = np.array([-0.3, -0.1, -0.2, -0.4])
    assert safe_reply(row, none_safe > 0, none_safe) == 1  # the largest clearance


def test_constant_velocity_path_and_gaps_by_hand():
    state = RobotState(1.0, 1.5, 0.0, 0.5)
    path = constant_velocity_path(state, 3, 0.2)
    assert path == pytest.approx(np.array([[1.0, 1.5], [1.1, 1.5], [1.2, 1.5]]))
    # (0.70 - 0.60) m/s * 2 s + 0.02 m; no advantage: the margin alone
    assert give_way_gap((0.60, 0.70), SafetyConfig()) == pytest.approx(0.22)
    assert give_way_gap((0.60, 0.55), SafetyConfig()) == pytest.approx(0.02)
    assert bumper_gap(RobotState(2.0, 1.5, 0.0), RobotState(1.0, 1.0, 0.0), 0.3) == pytest.approx(0.7)
    turned = 0.15 * (np.cos(0.5) + np.sin(0.5))  # a footprint turned by 0.5 rad reaches further
    assert bumper_gap(RobotState(2.0, 1.5, 0.5), RobotState(1.0, 1.0, 0.0), 0.3) == pytest.approx(
        1.0 - 0.15 - turned
    )


def test_escape_reaches_the_edge_in_escape_s_at_full_speed():
    settings = Settings()
    library = CandidateLibrary(settings.trajectory, settings.trial.dt)
    state = RobotState(3.0, 1.4, 0.0, 0.55)
    config = SafetyConfig(escape_s=3.0)
    escape = escape_trajectory(library, state, v_max=0.6, target_y=2.35, config=config)
    fastest = library.single(state, v_max=0.6, acceleration=0.05, target=2.35)
    assert escape.x == pytest.approx(fastest.x)  # the same longitudinal profile
    y = escape.y
    assert y[0, 0] == pytest.approx(1.4) and y[1, 0] == pytest.approx(0.0)
    step_at_3s = round(3.0 / settings.trial.dt)
    assert y[0, step_at_3s:] == pytest.approx(2.35) and y[1, step_at_3s:] == pytest.approx(0.0)
    assert np.all(np.diff(y[0, : step_at_3s + 1]) > 0)  # monotone to the edge


@pytest.fixture(scope="module")
def fast_opponent_workshop():
    return Workshop(Settings().with_overrides(["opponent.v_max=0.68"]))


@pytest.mark.parametrize("opponent", ["level0", "greedy"])
def test_safe_gives_way_where_mixed_is_rear_ended(fast_opponent_workshop, opponent):
    # At 0.68 m/s the mixed controller's closing trials end in rear-end collisions (README sweep);
    # the safe one lets the opponent by instead, on the same seeds.
    w = fast_opponent_workshop
    outcomes = {}
    for controller in ("mixed", "safe"):
        outcomes[controller] = [
            Trial(w.settings, ego=w.ego(controller), opponent=w.opponent(parse_opponent(opponent)), seed=s)
            .run()
            .outcome
            for s in range(3)
        ]
    assert outcomes["mixed"].count("collision") >= 2
    assert "collision" not in outcomes["safe"]


def test_safe_equals_mixed_while_the_opponent_stays_far():
    # A random opponent never closes in (README): the filter never acts and the trial is mixed's.
    w = Workshop(Settings())
    runs = {}
    for controller in ("mixed", "safe"):
        trial = Trial(
            w.settings, ego=w.ego(controller), opponent=w.opponent(parse_opponent("random")), seed=4
        )
        result = trial.run()
        runs[controller] = (result.outcome, result.steps, result.final_gap)
    assert runs["safe"] == runs["mixed"]


def test_state_on_a_trajectory_by_hand():
    # velocity (0.6, 0.8): speed 1, heading atan2(0.8, 0.6); acceleration (0, 0.5):
    # tangential (0.6 * 0 + 0.8 * 0.5) / 1 = 0.4, turn rate (0.6 * 0.5 - 0.8 * 0) / 1 = 0.3
    samples = np.zeros((3, 2, 2))
    samples[:, 1] = [[2.0, 1.5], [0.6, 0.8], [0.0, 0.5]]
    state = state_on(Trajectory(samples), 5)  # past the end: the last sample
    assert (state.x, state.y, state.v, state.w, state.a) == pytest.approx((2.0, 1.5, 1.0, 0.3, 0.4))
    assert state.theta == pytest.approx(np.arctan2(0.8, 0.6))
    assert state.velocity() == pytest.approx((0.6, 0.8)) and state.acceleration() == pytest.approx((0.0, 0.5))
    assert state_on(Trajectory(samples), 0).v == 0.0  # standing still


class _AlwaysChecking(EgoController):
    """The safe controller without its out-of-reach shortcut: the escape check at every step."""

    def _out_of_reach(self, observation, required):
        return False


def test_the_out_of_reach_shortcut_changes_no_trial():
    w = Workshop(Settings().with_overrides(["opponent.v_max=0.63", "trial.duration_s=30"]))
    for opponent, seed in (("level0", 2), ("greedy", 1)):  # the opponent close at most steps
        runs = []
        for cls in (EgoController, _AlwaysChecking):
            ego = cls(w.settings, mixing=True, safety=True, tracker=w.tracker("ego"), model=w.model)
            trial = Trial(w.settings, ego=ego, opponent=w.opponent(parse_opponent(opponent)), seed=seed)
            records = []
            trial.run(on_step=lambda r, records=records: records.append((r.ego.x, r.ego.y, r.outcome)))
            runs.append(records)
        assert runs[0] == runs[1]


@pytest.mark.parametrize("size", [0.3, 0.5])
def test_footprints_reach_touches_only_corner_to_corner(size):
    """Two squares turned by 45 deg, corners pointing at each other along the track, touch at a
    centre distance of two half-diagonals; any other headings need less."""
    reach = footprint_reach(size)
    assert reach == pytest.approx(2 * size / np.sqrt(2))
    turned = np.pi / 4
    assert footprints_overlap(RobotState(0.0, 1.5, turned), RobotState(reach - 1e-6, 1.5, turned), size)
    assert not footprints_overlap(RobotState(0.0, 1.5, turned), RobotState(reach + 1e-6, 1.5, turned), size)
    rng = np.random.default_rng(5)
    for theta_a, theta_b in rng.uniform(-np.pi, np.pi, (200, 2)):
        assert not footprints_overlap(RobotState(0.0, 1.5, theta_a), RobotState(reach, 1.5, theta_b), size)

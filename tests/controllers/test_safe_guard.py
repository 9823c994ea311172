"""The safe controller's kept escape, piece by piece: which edge, from where, checked how far ahead.

Each test builds the one situation where the answer is known by hand (an opponent prediction put
exactly on an escape path at one instant, a constant-velocity opponent driving into a wall, an
opponent heading to one side of the ego) and asks the controller's own method.
"""

from __future__ import annotations

import numpy as np
import pytest

from app.race.players import Workshop, parse_opponent
from app.race.trial import Trial
from controllers.config import Settings, TrackConfig
from controllers.ego import EgoController
from controllers.kinematics import RobotState
from controllers.players import Observation
from controllers.safety import (
    escape_samples,
    give_way_side,
    path_headings,
    safe_reply,
    state_on,
    turning_lateral,
)
from controllers.trajectories import Trajectory

FAR = -100.0
"""x of a prediction that is nowhere near the ego [m]."""
POINTS = 26
"""Samples of a 5 s candidate at dt 0.2 s [-]."""


def _ego(*overrides: str):
    settings = Settings().with_overrides(list(overrides))
    return Workshop(settings).ego("safe"), settings


def _observation(own: RobotState, other: RobotState, step: int = 0) -> Observation:
    return Observation(step, step * 0.2, own, other, np.zeros((step + 1, 2)))


def _predictions(level: int, escape: np.ndarray | None = None, *, offset: int = 1, first: int = 0):
    """(3, POINTS, 2) predictions far behind, but level ``level``'s on ``escape`` from escape
    sample ``first`` on, sample i of the prediction at escape sample i - ``offset``."""
    predictions = np.full((3, POINTS, 2), FAR)
    predictions[:, :, 1] = 1.5
    if escape is not None:
        for i in range(POINTS):
            if first <= i - offset < len(escape):
                predictions[level, i] = escape[i - offset]
    return predictions


COINCIDENT = -0.3
"""Clearance of two footprints of side 0.3 m in one place with one heading: -side [m]."""


def _escapes(ego, settings, start: RobotState) -> np.ndarray:
    """(2, POINTS, 2) positions of the escapes to the low and the high edge from ``start``."""
    track = settings.track
    samples = escape_samples(
        ego.model.library,
        start,
        v_max=settings.ego.v_max,
        targets=(track.y_min, track.y_max),
        config=settings.safety,
    )
    return samples[:, 0]


STANDING_FAR_BEHIND = RobotState(FAR, 1.5, 0.0, 0.0)
START = RobotState(10.0, 1.5, 0.0, 0.5)


def _checking(belief, *, step: int = 0, decided_at: int = 0, overrides: tuple[str, ...] = ()):
    """A safe ego that decided at ``decided_at`` with ``belief``, at ``step`` (the opponent far
    behind), and its escape to the low edge from START [m]."""
    ego, settings = _ego(*overrides)
    ego.belief, ego._decision_step = np.array(belief), decided_at
    return ego, _observation(START, STANDING_FAR_BEHIND, step), _escapes(ego, settings, START)[0]


@pytest.mark.parametrize(("backup_s", "checked"), [(3.0, 16), (0.2, 2)])
def test_the_escape_is_checked_over_backup_s_and_not_one_sample_more(backup_s, checked):
    """backup_s / dt + 1 samples (at least 2): a prediction that joins the low escape at its last
    checked sample makes it collide, one that joins it a sample later leaves it clear."""
    # the estimated level is 1
    ego, observation, low = _checking((0.2, 0.7, 0.1), overrides=(f"safety.backup_s={backup_s}",))
    # the escape starts one step ahead (lead 1): escape sample k meets prediction sample k + 1
    ego._predictions = _predictions(1, low, first=checked - 1)
    assert ego._escape_clearance(observation, START, 1)[0] == pytest.approx(COINCIDENT, abs=0.01)
    ego._predictions = _predictions(1, low, first=checked)
    assert ego._escape_clearance(observation, START, 1)[0] > 1.0
    # the same path as another level's prediction is not checked: only the estimated level is
    ego._predictions = _predictions(2, low)
    assert ego._escape_clearance(observation, START, 1)[0] > 1.0


def test_the_predictions_are_read_from_the_step_the_escape_starts():
    """Three steps after the decision, an escape one step ahead starts at prediction sample 4:
    on a prediction that runs along it from there the two coincide at every sample."""
    ego, observation, low = _checking((0.6, 0.3, 0.1), step=8, decided_at=5)
    ego._predictions = _predictions(0, low, offset=4)
    assert ego._escape_clearance(observation, START, 1)[0] == pytest.approx(COINCIDENT, abs=0.01)
    for wrong in (2, 3, 5, 6):  # read a sample or two off, the paths are 0.1-0.2 m apart
        ego._predictions = _predictions(0, low, offset=wrong)
        assert ego._escape_clearance(observation, START, 1)[0] > COINCIDENT + 0.05, wrong


def test_predictions_shorter_than_the_check_hold_their_last_sample():
    """backup 4.8 s from 5 steps after the decision reads past the 26 samples: the last one holds."""
    ego, observation, low = _checking((0.6, 0.3, 0.1), step=5, overrides=("safety.backup_s=4.8",))
    # escape sample k reads prediction sample min(6 + k, 25): samples 0..19 run along the escape
    ego._predictions = _predictions(0, low, offset=6)
    assert ego._escape_clearance(observation, START, 1)[0] == pytest.approx(COINCIDENT, abs=0.01)
    ego._predictions = _predictions(0, low, offset=6, first=19)  # only the last sample, 25, is on it
    assert ego._escape_clearance(observation, START, 1)[0] == pytest.approx(COINCIDENT, abs=0.01)
    ego._predictions = _predictions(0, low, offset=6, first=20)  # nothing left on it
    assert ego._escape_clearance(observation, START, 1)[0] > 1.0


@pytest.mark.parametrize("edge", ["low", "high"])
def test_the_constant_velocity_opponent_stops_at_the_wall(edge):
    """An opponent driving straight at a wall is checked where the wall holds it, not beyond."""
    ego, settings = _ego()
    track = settings.track
    ego.belief = np.array([0.6, 0.3, 0.1])
    ego._decision_step = 0
    ego._predictions = _predictions(0)
    side = 0 if edge == "low" else 1
    end = _escapes(ego, settings, START)[side][15]  # at the wall after escape_s = 3 s
    wall_y = track.y_min if edge == "low" else track.y_max
    assert end[1] == pytest.approx(wall_y)
    # 0.5 m/s straight across the track towards the wall, starting 0.4 m from it at the escape's
    # x at 3 s: without the wall it would be 1.2 m beyond it at escape sample 15 (t = 3.2 s)
    heading = -np.pi / 2 if edge == "low" else np.pi / 2
    start_y = wall_y + (0.4 if edge == "low" else -0.4)
    other = RobotState(float(end[0]), start_y, heading, 0.5)
    clearance = ego._escape_clearance(_observation(START, other), START, 1)
    assert clearance[side] < 0


def test_an_escape_from_a_given_state_starts_there():
    ego, settings = _ego()
    ahead = RobotState(12.0, 1.2, 0.1, 0.55)
    observation = _observation(START, STANDING_FAR_BEHIND)
    ego._edge = settings.track.y_max
    escape = ego._escape(observation, settings.track.y_min, ahead)
    assert escape.x[0, 0] == pytest.approx(12.0) and escape.y[0, 0] == pytest.approx(1.2)
    assert escape.y[0, -1] == pytest.approx(settings.track.y_min)  # the edge asked for
    now = ego._escape(observation)  # defaults: from now, to the edge given way to
    assert now.x[0, 0] == pytest.approx(START.x) and now.y[0, -1] == pytest.approx(settings.track.y_max)


@pytest.mark.parametrize(
    ("opponent_y", "vy", "edge"),
    [
        (1.40, 0.10, "low"),  # below now, but heading to 1.40 + 0.10 * 2 = 1.60 above the ego
        (1.40, 0.02, "high"),  # heading to 1.44: stays below the ego
        (1.70, -0.10, "high"),  # above now, heading to 1.50 below it
    ],
)
def test_the_ego_gives_way_on_its_side_of_where_the_opponent_heads_in_watch_s(opponent_y, vy, edge):
    ego, settings = _ego("safety.watch_s=2.0")
    own = RobotState(10.0, 1.55, 0.0, 0.5)
    speed = 0.6
    other = RobotState(9.0, opponent_y, float(np.arcsin(vy / speed)), speed)
    chosen, escape = ego._best_escape(_observation(own, other))
    expected = settings.track.y_min if edge == "low" else settings.track.y_max
    assert chosen == expected and escape.y[0, -1] == pytest.approx(expected)


def _euler_lateral(state: RobotState, duration_s: float, steps: int = 200_000) -> float:
    """y [m] after ``duration_s`` [s] at constant speed and turn rate, by small Euler steps."""
    y, theta, h = state.y, state.theta, duration_s / steps
    for _ in range(steps):
        y += state.v * np.sin(theta) * h
        theta += state.w * h
    return y


@pytest.mark.parametrize(
    "state",
    [
        RobotState(0.0, 1.4, 0.2, 0.6, 0.0),  # straight: y + v sin(theta) t
        RobotState(0.0, 1.4, 0.0333, 0.6, 0.3),  # turning up
        RobotState(0.0, 1.9, -0.3, 0.62, -0.5),  # turning down, further
        RobotState(0.0, 1.5, 0.1, 0.6, -0.4),  # heading up, turning down through level
    ],
)
def test_turning_lateral_is_the_arc_integrated(state):
    assert turning_lateral(state, 1.0) == pytest.approx(_euler_lateral(state, 1.0), abs=1e-5)
    assert turning_lateral(state, 2.0) == pytest.approx(_euler_lateral(state, 2.0), abs=1e-5)


def test_the_ego_gives_way_on_its_side_of_where_a_turning_opponent_heads():
    # the opponent heads slightly up (straight on it stays below the ego at 1.44 after 2 s) but turns
    # up at 0.3 rad/s: after 2 s it is at 1.4 + 0.6 / 0.3 (cos 0.0333 - cos 0.6333) = 1.787, above
    ego, settings = _ego("safety.watch_s=2.0")
    own = RobotState(10.0, 1.55, 0.0, 0.5)
    other = RobotState(9.0, 1.40, 0.0333, 0.6, 0.3)
    assert _euler_lateral(other, 2.0) == pytest.approx(1.787, abs=1e-3)
    chosen, _ = ego._best_escape(_observation(own, other))
    assert chosen == settings.track.y_min
    straight = RobotState(9.0, 1.40, 0.0333, 0.6, 0.0)
    assert ego._best_escape(_observation(own, straight))[0] == settings.track.y_max


@pytest.mark.parametrize(
    ("gap", "edge"),
    [(0.5, "high"), (0.3 * np.sqrt(2.0), "high"), (0.42, "low"), (0.3, "low")],  # at 0.3 sqrt 2: not closer
)
def test_the_ego_never_gives_way_across_a_close_opponents_nose(gap, edge):
    # the opponent, above the ego, turns down onto its lane: after watch_s 1 s it is at
    # 1.83 + 0.62 / -0.25 (cos 0.42 - cos 0.67) = 1.5095, below the ego at 1.55, so the ego would go
    # up, across the opponent's nose; that is allowed only with the centres at least 0.3 sqrt 2 =
    # 0.4243 m apart along the track, else the ego keeps to its side of the opponent: down
    ego, settings = _ego()
    own = RobotState(gap, 1.55, 0.0, 0.6)  # x - 0.0 is the gap to the last bit
    other = RobotState(0.0, 1.83, -0.42, 0.62, -0.25)
    assert _euler_lateral(other, 1.0) == pytest.approx(1.5095, abs=1e-3)
    expected = settings.track.y_min if edge == "low" else settings.track.y_max
    assert ego._best_escape(_observation(own, other))[0] == expected


def test_a_close_opponent_level_with_the_ego_leaves_it_the_side_with_more_room():
    # level with the ego (1.45 m, more room above on the 0.65 .. 2.35 m track) and 0.2 m behind,
    # heading and turning up: the side of where it is now, not of where it turns to (below it)
    ego, settings = _ego()
    own = RobotState(10.0, 1.45, 0.0, 0.6)
    other = RobotState(9.8, 1.45, 0.3, 0.6, 0.2)
    assert ego._best_escape(_observation(own, other))[0] == settings.track.y_max
    far = RobotState(9.0, 1.45, 0.3, 0.6, 0.2)  # 1 m behind: where it turns to, above: down
    assert ego._best_escape(_observation(own, far))[0] == settings.track.y_min


def test_give_way_side_by_hand():
    track = TrackConfig(y_min=1.0, y_max=2.0)
    assert give_way_side(1.6, 1.4, track) == 2.0  # ego above: up
    assert give_way_side(1.4, 1.6, track) == 1.0  # ego below: down
    assert give_way_side(1.8, 1.8, track) == 1.0  # level, more room below
    assert give_way_side(1.2, 1.2, track) == 2.0  # level, more room above
    assert give_way_side(1.5, 1.5, track) == 2.0  # level in the middle: up (the tie rule)
    wide = TrackConfig()  # 0.65 .. 2.35
    assert give_way_side(1.0, 1.0, wide) == wide.y_max and give_way_side(2.2, 2.2, wide) == wide.y_min


# --- the guard: when to give way, which way, when to block again ----------------------------------
# Exact binary numbers: ego 0.5 m/s, opponent 0.75 m/s, robots 0.5 m: the give-way gap is
# (0.75 - 0.5) * yield_s 2 + margin 0.25 = 0.75 m, blocking resumes beyond 0.75 + 0.25 = 1.0 m.
EXACT = [
    "ego.v_max=0.5",
    "opponent.v_max=0.75",
    "track.robot_size=0.5",
    "safety.margin=0.25",
    "safety.yield_s=2.0",
    "safety.release_gap=0.25",
]


class _Spy:
    """Stands in for the escape check: records what it was asked, answers ``answer`` [m]."""

    def __init__(self, answer):
        self.answer, self.calls = np.asarray(answer, dtype=float), []

    def __call__(self, observation, start, lead):
        self.calls.append((start, lead))
        return self.answer


def _guarded(answer, *, belief=(0.5, 0.3, 0.2), kept=None, step=7, reference_step=5, overrides=()):
    ego, settings = _ego(*EXACT, *overrides)
    own = RobotState(10.0, 1.2, 0.0, 0.5)
    other = RobotState(9.0, 1.0, 0.0, 0.75)  # 1 m behind: not out of reach
    ego._reference = ego.model.library.single(own, v_max=0.5, acceleration=0.05, target=2.0)
    ego._reference_step, ego._decision_step = reference_step, reference_step
    ego._predictions = _predictions(0)
    ego.belief = np.array(belief)
    if kept is not None:  # else what reset() left: nothing kept
        ego._kept = kept
    spy = ego._escape_clearance = _Spy(answer)
    return ego, settings, _observation(own, other, step), spy


def test_the_escape_is_checked_from_where_the_reference_is_one_step_ahead():
    ego, _, observation, spy = _guarded([1.0, 1.0])
    ego._guard(observation)
    ((start, lead),) = spy.calls
    reference = ego._reference  # kept: both escapes clear
    assert lead == 1 and ego._edge is None
    # two steps after the reference was set, the next step's state is its sample 3
    assert (start.x, start.y) == pytest.approx((reference.x[0, 3], reference.y[0, 3]))
    assert start.v == pytest.approx(np.hypot(reference.x[1, 3], reference.y[1, 3]))


@pytest.mark.parametrize(
    ("answer", "kept"),
    [([0.75, -1.0], [True, False]), ([-1.0, 0.75], [False, True]), ([0.8, 0.9], [True, True])],
)
def test_an_escape_clear_by_the_give_way_gap_is_kept(answer, kept):
    """Clear means at least the give-way gap (0.75 m here, equal counts); any clear edge will do."""
    ego, _, observation, _ = _guarded(answer)
    reference = ego._reference
    ego._guard(observation)
    assert ego._edge is None and ego._reference is reference
    assert ego._kept.tolist() == kept


@pytest.mark.parametrize(
    ("belief", "kept", "edge"),
    [
        ((0.5, 0.3, 0.2), None, "high"),  # the side of where the opponent heads: it is below the ego
        ((0.5, 0.3, 0.2), [True, False], "high"),  # not confident: the kept escape is not used
        ((0.8, 0.1, 0.1), [True, False], "low"),  # confident (0.8 counts): the one clear a step ago
        ((0.8, 0.1, 0.1), [False, True], "high"),  # confident, and the kept one is that side anyway
        ((0.8, 0.1, 0.1), None, "high"),  # confident, but no escape kept since the reset
    ],
)
def test_with_no_escape_clear_the_ego_gives_way_now(belief, kept, edge):
    ego, settings, observation, _ = _guarded(
        [0.7, 0.7], belief=belief, kept=None if kept is None else np.array(kept)
    )
    ego._guard(observation)
    expected = settings.track.y_min if edge == "low" else settings.track.y_max
    assert ego._edge == expected and ego._reference_step == observation.step
    escape = ego._reference  # the escape to that edge, from the state now
    assert (escape.x[0, 0], escape.y[0, 0]) == pytest.approx((10.0, 1.2))
    assert escape.y[0, -1] == pytest.approx(expected)


@pytest.mark.parametrize(("confident_belief", "edge"), [(0.9, "high"), (0.6, "low"), (0.5, "low")])
def test_how_confident_the_belief_must_be_is_a_setting(confident_belief, edge):
    """The belief (0.6, 0.3, 0.1), the low escape kept: trusted from a confident_belief of 0.6 down."""
    ego, settings, observation, _ = _guarded(
        [0.7, 0.7],
        belief=(0.6, 0.3, 0.1),
        kept=np.array([True, False]),
        overrides=(f"safety.confident_belief={confident_belief}",),
    )
    ego._guard(observation)
    assert ego._edge == (settings.track.y_min if edge == "low" else settings.track.y_max)


def test_giving_way_ends_once_the_gap_exceeds_the_give_way_gap_by_release_gap():
    for gap, still in ((0.99, True), (1.0, True), (1.01, False)):
        ego, settings, observation, spy = _guarded([1.0, 1.0])
        ego._edge = settings.track.y_max
        # bumper gap = dx - 0.25 - 0.25 with both heading along the track
        other = RobotState(10.0 - gap - 0.5, 1.0, 0.0, 0.75)
        ego._guard(_observation(observation.own, other, observation.step))
        assert (ego._edge == settings.track.y_max) == still and (ego._edge is None) == (not still), gap
        assert spy.calls == []  # while giving way nothing else is checked


def test_out_of_reach_no_check_and_nothing_kept():
    ego, _, observation, spy = _guarded([-1.0, -1.0], kept=np.array([True, False]))
    far = RobotState(-5.0, 1.0, 0.0, 0.75)
    ego._guard(_observation(observation.own, far, observation.step))
    assert spy.calls == [] and ego._kept is None and ego._edge is None


@pytest.mark.parametrize("ego_speed", [0.5, 0.2, 0.7])
def test_out_of_reach_by_hand(ego_speed):
    """Out of reach when the gap of the centres exceeds what the opponent at 1.05 v_max closes
    on the ego's forward speed in backup_s + 2 dt (nothing when the ego is faster: 0.7 m/s), plus
    both footprints turned 45 deg (0.3 sqrt 2 m) and the required gap plus 0.05 m."""
    ego, settings = _ego()
    own = RobotState(10.0, 1.5, 0.3, ego_speed)
    closing = max(settings.opponent.v_max * 1.05 - ego_speed * np.cos(0.3), 0.0)
    assert (closing == 0.0) == (ego_speed == 0.7)
    horizon = settings.safety.backup_s + 2 * settings.trial.dt
    required = 0.1
    edge = required + 0.05 + 0.3 * np.sqrt(2.0) + closing * horizon
    for distance, out in ((edge + 1e-6, True), (edge - 1e-6, False)):
        other = RobotState(own.x - distance, 1.5, 0.0, 0.61)
        assert ego._out_of_reach(_observation(own, other), required) == out, distance


def test_state_on_a_slow_turning_trajectory_by_hand():
    # velocity (0.3, 0.4): speed 0.5; acceleration (0.2, 0.1): turn rate (0.3 * 0.1 - 0.4 * 0.2)
    # / 0.25 = -0.2, tangential (0.3 * 0.2 + 0.4 * 0.1) / 0.5 = 0.2
    samples = np.zeros((3, 3, 2))
    samples[:, 2] = [[4.0, 1.1], [0.3, 0.4], [0.2, 0.1]]
    state = state_on(Trajectory(samples), 2)
    assert (state.x, state.y, state.v, state.w, state.a) == pytest.approx((4.0, 1.1, 0.5, -0.2, 0.2))
    # standing (speed^2 below 1e-12): where it is, heading along the track, nothing applied
    samples[:, 1] = [[3.0, 1.7], [1e-7, 0.0], [0.0, 0.3]]
    standing = state_on(Trajectory(samples), 1)
    assert (standing.x, standing.y, standing.theta, standing.v, standing.w, standing.a) == (
        3.0,
        1.7,
        0,
        0,
        0,
        0,
    )
    samples[:, 1] = [[3.0, 1.7], [1e-6, 0.0], [0.0, 0.0]]  # speed^2 exactly 1e-12: moving
    assert state_on(Trajectory(samples), 1).v == pytest.approx(1e-6)


def test_confident_give_way_switches_to_the_escape_kept_clear_on_either_side():
    # the opponent is above the ego: by its heading the ego would give way down, but only the
    # escape up was clear a step ago and the belief is confident: up
    ego, settings, observation, _ = _guarded(
        [0.7, 0.7], belief=(0.1, 0.85, 0.05), kept=np.array([False, True])
    )
    above = RobotState(9.0, 1.4, 0.0, 0.75)
    ego._guard(_observation(observation.own, above, observation.step))
    assert ego._edge == settings.track.y_max


# --- the decision of the safe controller: the filter, the blend, the record ------------------------
class _Scripted(EgoController):
    """The safe controller with its two clearance checks answered by the test: ``pair`` (or None:
    the game's own choices) as the safe best / fail-safe candidates, ``of`` as every candidate's
    clearance [m], ``blend`` as the mixed reference's clearance [m]."""

    pair: list[int] | None = None
    of: np.ndarray = np.zeros(9)
    blend: float = 1.0

    def _safe_choices(self, game, predictions, observation, levels):
        own = [game.ego_choice[levels[0] + 1], game.ego_choice[levels[1] + 1]]
        return (list(self.pair) if self.pair is not None else own), self.of

    def _clearance(self, paths, predictions, observation):
        self.blends = getattr(self, "blends", 0) + 1
        return np.array([self.blend])


def _decided(pair=None, *, blend=1.0, potential_before=0.0, of=None, edge=None):
    """One first decision (P_c goes from ``potential_before`` up by 0.05, at most to 0.2)."""
    settings = Settings()
    w = Workshop(settings)
    ego = _Scripted(settings, mixing=True, safety=True, tracker=w.tracker("ego"), model=w.model)
    ego.pair, ego.blend = pair, blend
    ego.of = np.arange(9) / 10.0 + 0.5 if of is None else np.asarray(of, dtype=float)
    ego.potential, ego._edge = potential_before, edge
    own, other = RobotState(10.0, 1.5, 0.0, 0.5), RobotState(9.0, 1.2, 0.0, 0.6)
    return ego, ego.decide(_observation(own, other)), settings


def _same(a, b) -> bool:
    """The same reference (to rounding: a blend of a candidate with itself is that candidate)."""
    return np.allclose(a.points(), b.points(), rtol=0.0, atol=1e-12)


def test_a_decision_the_filter_leaves_alone():
    ego, decision, _ = _decided(potential_before=-0.05)  # P_c 0: no blend to check
    game = decision.game
    best = game.ego_choice[decision.best_level]
    assert decision.filtered is False and decision.giving_way is False
    assert decision.clearance == pytest.approx(ego.of[best]) and getattr(ego, "blends", 0) == 0
    assert _same(decision.mixed, decision.best) and decision.potential == 0.0


def test_a_decision_the_filter_changes():
    ego, decision, _ = _decided([2, 6], potential_before=-0.05)
    game = decision.game
    own = [game.ego_choice[decision.best_level], game.ego_choice[decision.fail_safe_level]]
    assert decision.filtered == (own != [2, 6])
    best, fail_safe = game.trajectories("ego", [2, 6])
    assert _same(decision.best, best) and _same(decision.fail_safe, fail_safe)
    assert decision.clearance == pytest.approx(ego.of[2])  # the best's, not the fail-safe's
    assert getattr(ego, "blends", 0) == 0  # P_c 0: the mixed reference is the best


@pytest.mark.parametrize(
    ("blend", "of_best", "tracks_best", "clearance"),
    [
        (0.0, 0.5, True, 0.5),  # the blend cuts a corner the best keeps clear of: the best
        (0.019, 0.02, True, 0.02),  # the best exactly at the margin still counts as clear
        (0.02, 0.5, False, 0.02),  # a blend exactly at the margin is clear: the blend
        (0.3, 0.5, False, 0.3),  # a clear blend: its clearance is the decision's
        (0.0, 0.01, False, 0.0),  # nothing clear either way: the blend, and its clearance
    ],
)
def test_the_blend_of_different_candidates_is_checked(blend, of_best, tracks_best, clearance):
    of = np.full(9, 0.7)
    of[2] = of_best
    ego, decision, _ = _decided([2, 6], blend=blend, of=of)
    assert decision.potential == pytest.approx(0.05) and ego.blends == 1
    best, fail_safe = decision.game.trajectories("ego", [2, 6])
    assert _same(decision.mixed, best) == tracks_best
    if not tracks_best:
        assert _same(decision.mixed, best.blend(fail_safe, 0.05))
    assert decision.clearance == pytest.approx(clearance)
    own = [decision.game.ego_choice[decision.best_level], decision.game.ego_choice[decision.fail_safe_level]]
    assert decision.filtered == (tracks_best or own != [2, 6])


@pytest.mark.parametrize(("pair", "before"), [([4, 4], 0.0), ([2, 6], -0.05)])
def test_no_blend_to_check_when_it_is_the_best(pair, before):
    """Equal candidates, or P_c 0: the mixed reference is the best, checked with the candidates."""
    ego, decision, _ = _decided(pair, blend=-1.0, potential_before=before)
    assert getattr(ego, "blends", 0) == 0 and _same(decision.mixed, decision.best)
    assert decision.clearance == pytest.approx(ego.of[pair[0]])


def test_while_giving_way_the_decision_tracks_the_escape():
    _, decision, settings = _decided(edge=None)
    ego, giving, _ = _decided(edge=settings.track.y_max)
    assert giving.giving_way is True and decision.giving_way is False
    assert giving.mixed.y[0, -1] == pytest.approx(settings.track.y_max)
    assert ego._reference is giving.mixed and _same(giving.best, decision.best)


# --- the candidates' check ----------------------------------------------------------------------
def _line(points: int = POINTS) -> np.ndarray:
    """(1, points, 2): an ego path along y = 1.5 from x = 10 m at 0.5 m/s, every 0.2 s."""
    return np.stack((10.0 + 0.1 * np.arange(points), np.full(points, 1.5)), axis=1)[None]


@pytest.mark.parametrize(
    ("overrides", "level", "checked"),
    [
        ((), 1, 25),  # the estimated level: horizon_s / dt + 1 samples
        ((), 2, 13),  # another level: other_levels_s / dt + 1
        ((), 0, 13),
        (("safety.horizon_s=0.2",), 1, 2),
        (("safety.horizon_s=0.2",), 2, 2),  # never beyond horizon_s
        (("safety.horizon_s=9.0", "safety.other_levels_s=9.0"), 2, POINTS),  # at most the candidate's
        (("safety.other_levels_s=0.2",), 0, 2),
    ],
)
def test_candidates_are_checked_over_horizon_s_other_levels_over_their_own(overrides, level, checked):
    ego, _ = _ego(*overrides)
    ego.belief = np.array([0.3, 0.5, 0.2])  # level 1 is the estimated one
    path = _line()
    observation = _observation(START, STANDING_FAR_BEHIND)
    last = _predictions(level, path[0], offset=0, first=checked - 1)
    assert ego._clearance(path, last, observation)[0] == pytest.approx(COINCIDENT, abs=1e-9)
    if checked < POINTS:
        later = _predictions(level, path[0], offset=0, first=checked)
        assert ego._clearance(path, later, observation)[0] > 1.0


def test_candidates_are_checked_against_the_opponent_keeping_its_velocity():
    ego, _ = _ego()
    path = _line()
    # the opponent 0.2 m behind the path's start at the path's speed: always 0.2 m apart
    behind = RobotState(9.8, 1.5, 0.0, 0.5)
    clearance = ego._clearance(path, _predictions(0), _observation(START, behind))[0]
    assert clearance == pytest.approx(0.2 - 0.3)


@pytest.mark.parametrize(("horizon_s", "last"), [(4.8, 24), (2.4, 12)])
def test_the_constant_velocity_opponent_is_checked_over_horizon_s(horizon_s, last):
    """1 m behind at 0.6 m/s against the path's 0.5: the bumper gap 0.7 - 0.02 i m at sample i,
    smallest at the last sample checked (whatever other_levels_s)."""
    ego, _ = _ego(f"safety.horizon_s={horizon_s}", "safety.other_levels_s=0.2")
    behind = RobotState(9.0, 1.5, 0.0, 0.6)
    clearance = ego._clearance(_line(), _predictions(0), _observation(START, behind))[0]
    assert clearance == pytest.approx(0.7 - 0.02 * last)


class _Cleared(EgoController):
    """The safe controller whose candidate check answers ``answer`` [m] for every candidate."""

    answer: np.ndarray

    def _clearance(self, paths, predictions, observation):
        return self.answer


def test_a_candidate_exactly_at_the_margin_is_safe():
    settings = Settings()
    w = Workshop(settings)
    ego = _Cleared(settings, mixing=True, safety=True, tracker=w.tracker("ego"), model=w.model)
    own, other = RobotState(10.0, 1.5, 0.0, 0.5), RobotState(9.0, 1.2, 0.0, 0.6)
    game = ego.model.play(own, other)
    levels = (1, 2)
    wanted = [game.ego_choice[2], game.ego_choice[3]]  # the game's replies to levels 1 and 2
    assert wanted != [0, 0]
    ego.answer = np.full(game.reward.shape[1], settings.safety.margin)  # all exactly at the margin
    choices, clearance = ego._safe_choices(
        game, game.opponent_predictions(), _observation(own, other), levels
    )
    assert choices == wanted and clearance is ego.answer
    ego.answer = np.full(game.reward.shape[1], settings.safety.margin - 1e-3)  # none: most clear
    ego.answer[5] = settings.safety.margin - 1e-4
    choices, _ = ego._safe_choices(game, game.opponent_predictions(), _observation(own, other), levels)
    assert choices == [5, 5]


def test_path_headings_by_hand():
    paths = np.array([[[0.0, 0.0], [1.0, 1.0], [1.0, 2.0]]])
    assert path_headings(paths) == pytest.approx(np.array([[np.pi / 4, np.pi / 2, np.pi / 2]]))
    single = np.array([[[3.0, 1.0]], [[4.0, 2.0]]])  # (2, 1, 2): one point each, no heading: 0
    headings = path_headings(single)
    assert headings.shape == (2, 1) and np.all(headings == 0.0)


def test_safe_reply_ties_on_the_nanometre_grid():
    # rewards 0.4 nm apart tie (the game's 1e-9 m grid): the lower index
    row = np.array([0.5 + 4e-10, 0.5])
    assert safe_reply(row, np.array([True, True]), np.zeros(2)) == 0
    # with none safe, clearances 0.4 nm apart tie too
    assert safe_reply(np.zeros(2), np.array([False, False]), np.array([-0.1, -0.1 + 4e-10])) == 0
    assert safe_reply(np.zeros(2), np.array([False, False]), np.array([-0.1, -0.1 + 4e-9])) == 1


def test_a_trials_actions_say_when_the_safe_controller_gives_way():
    # greedy at 0.63 m/s, seed 30: the safe controller gives way once and is overtaken
    settings = Settings().with_overrides(["opponent.v_max=0.63"])
    workshop = Workshop(settings)
    flags, ys = {}, {}
    for controller in ("safe", "mixed"):
        trial = Trial(
            settings,
            ego=workshop.ego(controller),
            opponent=workshop.opponent(parse_opponent("greedy")),
            seed=30,
        )
        records = []
        trial.run(records.append)
        flags[controller] = [r.ego_action.giving_way for r in records]
        ys[controller] = [r.ego.y for r in records]
    assert not any(flags["mixed"])
    giving = flags["safe"]
    first = giving.index(True)
    assert not any(giving[:first]) and all(giving[first : first + 16])  # held for the whole escape
    y = ys["safe"][first + 15]  # 3.2 s into a 3 s escape: at a track edge
    assert min(abs(y - settings.track.y_min), abs(y - settings.track.y_max)) < 0.05

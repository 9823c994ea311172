"""The race world of the ego and several chasers: the start layout, collisions between any two
robots, who got past and when, and one chaser giving exactly the two-robot trial."""

from __future__ import annotations

import re

import numpy as np
import pytest

from app.race.multi import MultiTrial
from app.race.players import OpponentSpec, Workshop, parse_opponent, parse_race
from app.race.trial import Trial, initial_layout, initial_states
from app.race.world import first_overlap
from controllers.config import Settings
from controllers.kinematics import RobotState
from controllers.players import Action

BAD_RACES = [
    ("level1+level9", "race 'level1+level9': unknown chaser 'level9'"),
    ("level1+", "race 'level1+': an empty chaser name"),
    ("+level1", "race '+level1': an empty chaser name"),
    ("level1++level2", "an empty chaser name"),
    ("level0+level1+level2+random", "at most 3 chasers, got 4"),
    ("level1+human", "unknown chaser 'human'"),
    ("scripted:a.csv+level1", "unknown chaser 'scripted:a.csv'"),
]
"""Races ``parse_race`` refuses, with (the start of) the one line that says why; the command line
shows the same line (tests/test_cli_races.py)."""


def test_a_plus_joins_the_chasers_of_one_race():
    assert parse_race("level1+level2") == (OpponentSpec("level1"), OpponentSpec("level2"))
    assert parse_race("random+greedy+level0") == tuple(
        OpponentSpec(k) for k in ("random", "greedy", "level0")
    )
    assert parse_race("level2") == (OpponentSpec("level2"),)  # one name: the two-robot race
    assert parse_race("level0+level1+level2") == tuple(
        OpponentSpec(k) for k in ("level0", "level1", "level2")
    )


@pytest.mark.parametrize(("name", "message"), BAD_RACES)
def test_a_bad_race_is_refused_with_its_reason(name, message):
    with pytest.raises(ValueError, match=re.escape(message)):
        parse_race(name)


def test_an_unknown_chaser_is_told_the_chasers_there_are():
    with pytest.raises(ValueError) as refused:
        parse_race("level1+level9")
    assert str(refused.value) == (
        "race 'level1+level9': unknown chaser 'level9'; several chasers are each one of "
        "level0, level1, level2, random, greedy"
    )


SETTINGS = Settings()


class Constant:
    """A driver with a constant command and no tracker; records what it was shown."""

    kind = "constant"

    def __init__(self, v: float, w: float = 0.0):
        self.v, self.w = v, w
        self.seen: list = []

    def reset(self, seed: int) -> None:
        self.seen = []

    def act(self, observation) -> Action:
        self.seen.append(observation)
        return Action(self.v, self.w)


def test_a_three_robot_start_is_drawn_from_the_seed_gap_then_lane_per_chaser():
    # numpy's uniform(a, b) is a + (b - a) * random(): the four draws of seed 7 in order
    u = np.random.default_rng(7).random(4)
    gap1, y1, gap2, y2 = 0.5 + 1.5 * u[0], 0.8 + 1.4 * u[1], 0.5 + 1.5 * u[2], 0.8 + 1.4 * u[3]
    ego, (first, second) = initial_layout(SETTINGS, 7, 2)
    assert (ego.x, ego.y, ego.theta, ego.v) == (0.0, 1.5, 0.0, 0.5)
    assert first.x == pytest.approx(-gap1, abs=1e-15) and first.y == pytest.approx(y1, abs=1e-15)
    assert second.x == pytest.approx(-gap1 - gap2, abs=1e-15) and second.y == pytest.approx(y2, abs=1e-15)
    assert (first.theta, first.v, second.theta, second.v) == (0.0, 0.5, 0.0, 0.5)


@pytest.mark.parametrize("seed", [0, 1, 123])
def test_one_chaser_starts_exactly_where_the_two_robot_trial_does(seed):
    ego, (chaser,) = initial_layout(SETTINGS, seed, 1)
    assert (ego, chaser) == initial_states(SETTINGS, seed)


def test_no_two_robots_overlap_at_any_start():
    for seed in range(200):
        ego, chasers = initial_layout(SETTINGS, seed, 3)
        assert first_overlap((ego, *chasers), SETTINGS.track.robot_size) is None


def _exact(gap: float, y: float, *extra: str) -> Settings:
    return SETTINGS.with_overrides(
        [
            f"start.gap_min={gap}",
            f"start.gap_max={gap}",
            f"start.opponent_y_min={y}",
            f"start.opponent_y_max={y}",
            *extra,
        ]
    )


def test_a_chaser_running_into_another_ends_the_race_with_its_own_outcome():
    # Chasers 1 m and 2 m behind, both at y = 2.0 (0.5 m beside the ego's lane). Per step the ego
    # and chaser 1 move 0.125 m, chaser 2 0.25 m: their gap 1 - 0.125 k falls below one robot
    # (0.3 m) at step 6 (0.25 m), so the race ends at 1.2 s; the ego touched nobody.
    s = _exact(1.0, 2.0)
    race = MultiTrial(s, ego=Constant(0.625), chasers=[Constant(0.625), Constant(1.25)], seed=0)
    result = race.run()
    assert (result.outcome, result.steps, result.collided) == ("chaser_collision", 6, [1, 2])
    assert result.time_s == pytest.approx(1.2, abs=1e-12)
    assert [c["outcome"] for c in result.chasers] == ["chaser_collision", "chaser_collision"]
    assert result.overtaken_by == 0


def test_the_ego_hitting_a_chaser_is_a_collision_and_names_the_pair():
    # One chaser 1 m behind in the ego's lane, 0.125 m a step faster: their gap 1 - 0.125 k falls
    # below one robot at step 6
    s = _exact(1.0, 1.5)
    race = MultiTrial(s, ego=Constant(0.625), chasers=[Constant(1.25)], seed=0)
    result = race.run()
    assert (result.outcome, result.steps, result.collided) == ("collision", 6, [0, 1])
    assert result.chasers[0]["outcome"] == "collision"


def _separated_lanes_seed() -> tuple[int, float, float]:
    """The first seed whose two chasers' lanes (drawn as in the layout) are more than 0.35 m from
    the ego's (1.5) and from each other: nobody touches while they pass."""
    for seed in range(1000):
        u = np.random.default_rng(seed).random(4)
        y1, y2 = 0.8 + 1.4 * u[1], 0.8 + 1.4 * u[3]
        if min(abs(y1 - 1.5), abs(y2 - 1.5), abs(y1 - y2)) > 0.35:
            return seed, y1, y2
    raise AssertionError("no such seed")


def _passing(duration_s: float, second_v: float) -> tuple[MultiTrial, object]:
    seed, _, _ = _separated_lanes_seed()
    s = SETTINGS.with_overrides(["start.gap_min=1.0", "start.gap_max=1.0", f"trial.duration_s={duration_s}"])
    race = MultiTrial(s, ego=Constant(0.625), chasers=[Constant(1.25), Constant(second_v)], seed=seed)
    return race, race.run()


def test_overtaken_by_one_of_two_when_the_second_never_gets_past():
    # Chaser 1 (1 m behind, 0.25 m a step against the ego's 0.125) is level after 8 steps and
    # ahead after the 9th: past at 1.8 s. Chaser 2 keeps the ego's speed 2 m behind. 4 s = 20 steps.
    race, result = _passing(4.0, 0.625)
    assert (result.outcome, result.overtaken_by, result.steps) == ("overtaken", 1, 20)
    assert [c["outcome"] for c in result.chasers] == ["passed", "blocked"]
    assert result.chasers[0]["passed_s"] == pytest.approx(1.8, abs=1e-9)
    assert result.chasers[1]["passed_s"] is None
    assert result.final_gap == pytest.approx(2.0, abs=1e-9)  # to the chaser still behind


def test_the_race_ends_when_every_chaser_got_past():
    # Chaser 2 gains 0.0625 m a step from 2 m behind: level after 32 steps, ahead after the 33rd
    race, result = _passing(10.0, 0.9375)
    assert (result.outcome, result.overtaken_by, result.steps) == ("overtaken", 2, 33)
    assert result.time_s == pytest.approx(6.6, abs=1e-9)
    assert [c["passed_s"] for c in result.chasers] == [pytest.approx(1.8), pytest.approx(6.6)]


def test_every_driver_sees_every_other_robot():
    s = _exact(1.0, 2.0)
    ego, first, second = Constant(0.625), Constant(0.625), Constant(0.625)
    race = MultiTrial(s, ego=ego, chasers=[first, second], seed=0)
    race.step()
    race.step()
    seen = ego.seen[1]
    assert (seen.other.x, seen.others[0].x) == pytest.approx((-1.0 + 0.125, -2.0 + 0.125))
    assert seen.other_path.shape == (2, 2) and seen.others_paths[0].shape == (2, 2)
    mine = first.seen[1]
    assert mine.other.x == pytest.approx(0.125)  # a chaser's 'other' is the ego
    assert [o.x for o in mine.others] == pytest.approx([-2.0 + 0.125])  # and it sees chaser 2
    assert [o.x for o in second.seen[1].others] == pytest.approx([-1.0 + 0.125])


@pytest.mark.parametrize("controller", ["conventional", "mixed", "safe"])
@pytest.mark.parametrize("opponent", ["level1", "random", "greedy"])
def test_one_chaser_races_exactly_the_two_robot_trial(controller, opponent):
    workshop = Workshop(SETTINGS)
    for seed in (0, 2):
        two = Trial(
            SETTINGS,
            ego=workshop.ego(controller),
            opponent=workshop.opponent(parse_opponent(opponent)),
            seed=seed,
        ).run()
        one = MultiTrial(
            SETTINGS, ego=workshop.ego(controller), chasers=workshop.chasers(parse_race(opponent)), seed=seed
        ).run()
        assert (one.digest, one.outcome, one.steps, one.final_gap) == (
            two.digest,
            two.outcome,
            two.steps,
            two.final_gap,
        )
        assert one.mpc == two.mpc


def test_first_overlap_takes_the_egos_pairs_first():
    size = 0.3
    ego = RobotState(0.0, 1.5, 0.0)
    touching_ego = RobotState(-0.2, 1.5, 0.0)
    touching_both = RobotState(-0.3, 1.6, 0.0)  # overlaps chaser 1 (0.1 m off in x and y)
    assert first_overlap((ego, touching_ego, touching_both), size) == (0, 1)
    apart = RobotState(-1.0, 1.5, 0.0)
    behind_it = RobotState(-1.2, 1.55, 0.0)
    assert first_overlap((ego, apart, behind_it), size) == (1, 2)
    assert first_overlap((ego, apart), size) is None

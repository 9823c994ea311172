"""The rehearsal's scripted participants without a server: how skill shapes their driving, their
memory of a race, their answers and the spread of skills (app/study/rehearsal_*.py)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from app.study.rehearsal import participant_skills
from app.study.rehearsal_answers import Experience, RaceMemory, answer
from app.study.rehearsal_driving import DrivingStyle, ParticipantDriver, Pose

DT = 0.2


def far_then_in_the_way(t: float, switch_s: float) -> tuple[Pose, Pose]:
    """Own robot at y 1.5 heading along the track; the ego 3 m ahead until ``switch_s``, then
    0.35 m ahead in the same lane (less than every skill's caution distance, robots overlapping)."""
    own = Pose(0.6 * t, 1.5, 0.0, 0.6)
    ahead = 3.0 if t < switch_s - 1e-9 else 0.35
    return own, Pose(own.x + ahead, 1.5, 0.0, 0.6)


def first_brake(skill: float, switch_s: float = 2.0) -> tuple[float, float]:
    """(race time of the first input with the brake pressed [s], how hard [-])."""
    driver = ParticipantDriver(skill, seed=1)
    for k in range(40):
        t = round(k * DT, 9)
        wheel = driver.respond(t, *far_then_in_the_way(t, switch_s))
        if wheel.brake > 0:
            return t, wheel.brake
    raise AssertionError("never braked")


@pytest.mark.parametrize(
    ("skill", "reaction_s", "brake"),
    # reaction 0.2 s + 0.4 s x (1 - skill), brake 0.3 + 0.7 x (1 - skill): at 1, 0.5 and 0
    [(1.0, 0.2, 0.3), (0.5, 0.4, 0.65), (0.0, 0.6, 1.0)],
)
def test_a_driver_answers_a_robot_in_the_way_after_their_reaction_time(skill, reaction_s, brake):
    t, pressed = first_brake(skill)
    assert t == pytest.approx(2.0 + reaction_s)  # the first scene with the ego close is at 2.0 s
    assert pressed == pytest.approx(brake)


def test_a_better_driver_reacts_sooner_brakes_less_and_aims_more_precisely():
    styles = [DrivingStyle.of_skill(s) for s in (0.0, 0.25, 0.5, 0.75, 1.0)]
    for worse, better in zip(styles, styles[1:], strict=False):
        assert better.reaction_s < worse.reaction_s
        assert better.brake < worse.brake and better.caution_m < worse.caution_m
        assert better.aim_sd_m < worse.aim_sd_m and better.tremor_sd < worse.tremor_sd
        assert better.steer_gain < worse.steer_gain  # a high gain with a long delay overshoots


@pytest.mark.parametrize("skill", [-0.1, 1.5, math.nan])
def test_a_skill_outside_zero_to_one_is_refused(skill):
    with pytest.raises(ValueError, match="skill must be in"):
        DrivingStyle.of_skill(skill)


def cruise(driver: ParticipantDriver, trial: int, steps: int = 150) -> list[tuple[float, float, float]]:
    """The inputs for a straight cruise 4 m behind the ego, both in the middle lane."""
    driver.start_trial(trial)
    out = []
    for k in range(steps):
        t = round(k * DT, 9)
        own = Pose(0.6 * t, 1.5, 0.0, 0.6)
        wheel = driver.respond(t, own, Pose(own.x + 4.0, 1.5, 0.0, 0.6))
        out.append((wheel.steering, wheel.throttle, wheel.brake))
    return out


def test_the_same_seed_and_scenes_give_the_same_inputs_and_another_seed_others():
    first = cruise(ParticipantDriver(0.5, seed=3), trial=2)
    assert cruise(ParticipantDriver(0.5, seed=3), trial=2) == first
    assert cruise(ParticipantDriver(0.5, seed=4), trial=2) != first
    assert cruise(ParticipantDriver(0.5, seed=3), trial=3) != first  # each trial its own draws


def test_a_state_sent_again_gets_the_same_input():
    driver = ParticipantDriver(0.3, seed=5)
    own, ego = Pose(0.0, 1.2, 0.1, 0.6), Pose(1.0, 1.6, 0.0, 0.6)
    once = driver.respond(0.4, own, ego)
    assert driver.respond(0.4, own, ego) == once


def test_a_worse_driver_steers_more_noisily_on_a_straight_cruise():
    def steering_sd(skill: float) -> float:
        inputs = cruise(ParticipantDriver(skill, seed=9), trial=1)
        return float(np.std([s for s, _, _ in inputs]))

    assert steering_sd(0.0) > 2 * steering_sd(1.0)
    assert all(-1.0 <= s <= 1.0 for s, _, _ in cruise(ParticipantDriver(0.0, seed=9), trial=1))


def test_a_race_memory_counts_what_the_participant_saw():
    memory = RaceMemory()
    # (t, own y, own x, ego x, ego y, wall): close = 0 < ego x - own x < 0.6 m
    memory.see(0.2, 1.0, 0.0, 1.0, 1.5, 0)  # 1.0 m behind: not close
    memory.see(0.4, 1.0, 0.6, 1.1, 1.5, 0)  # 0.5 m: close, the ego did not move across
    memory.see(0.4, 1.0, 0.6, 1.1, 1.5, 0)  # the same state again: not counted
    memory.see(0.6, 1.0, 0.8, 1.2, 1.4, -1)  # 0.4 m: close, ego 0.1 m towards own y in 0.2 s (0.5 m/s)
    memory.see(0.8, 1.0, 0.9, 1.3, 1.45, 0)  # 0.4 m: close, ego moved away
    assert (memory.steps, memory.close_steps, memory.wall_steps, memory.crossing_steps) == (4, 3, 1, 1)
    assert memory.closest_m == pytest.approx(0.4)


def test_an_experience_is_the_shares_of_the_races_asked_about():
    a = RaceMemory(outcome="collision", steps=10, close_steps=4, wall_steps=1, crossing_steps=2)
    b = RaceMemory(outcome="blocked", steps=30, close_steps=6, wall_steps=3, crossing_steps=0)
    unfinished = RaceMemory(outcome=None, steps=50, close_steps=50)
    e = Experience.of(0.4, [a, b, unfinished])
    assert (e.collision, e.blocked, e.overtaken) == (0.5, 0.5, 0.0)
    assert e.close == pytest.approx(10 / 40) and e.wall == pytest.approx(4 / 40)
    assert e.crossing == pytest.approx(2 / 10)


NASA_TLX = ("mental", "physical", "temporal", "performance", "effort", "frustration")


def raw_tlx(skill: float, seed: int) -> float:
    """The mean of the six NASA-TLX sliders a participant of ``skill`` gives after clean blocked races."""
    rng = np.random.default_rng(seed)
    experience = Experience.of(skill, [RaceMemory(outcome="blocked", steps=300)])
    items = [{"id": i, "kind": "slider", "step": 5.0, "anchors": ["a", "b"]} for i in NASA_TLX]
    return float(np.mean([answer(item, "nasa_tlx", experience, rng) for item in items]))


def test_a_worse_driver_reports_more_workload():
    worse = np.mean([raw_tlx(0.1, seed) for seed in range(20)])
    better = np.mean([raw_tlx(0.9, seed) for seed in range(20)])
    assert worse > better + 10


def test_a_collision_makes_the_robot_seem_more_aggressive_and_less_fair():
    def mean_answer(item_id: str, outcome: str) -> float:
        experience = Experience.of(0.5, [RaceMemory(outcome=outcome, steps=300)])
        rng = np.random.default_rng(0)
        item = {"id": item_id, "kind": "likert", "points": 7, "anchors": ["a", "b"]}
        return float(np.mean([answer(item, "robot_behaviour", experience, rng) for _ in range(50)]))

    assert mean_answer("aggressive", "collision") > mean_answer("aggressive", "blocked") + 2
    assert mean_answer("fair", "collision") < mean_answer("fair", "blocked") - 2


def test_every_answer_is_one_its_item_takes():
    rng = np.random.default_rng(1)
    experience = Experience.of(0.0, [RaceMemory(outcome="collision", steps=100, wall_steps=100)])
    for _ in range(200):
        slider = answer({"id": "x", "kind": "slider", "step": 2.5}, "mine", experience, rng)
        assert 0 <= slider <= 100 and slider / 2.5 == int(slider / 2.5)
        likert = answer({"id": "frustration", "kind": "likert", "points": 5}, "mine", experience, rng)
        assert isinstance(likert, int) and 1 <= likert <= 5
        assert answer({"id": "c", "kind": "choice", "options": ["L", "R"]}, "mine", experience, rng) in (
            "L",
            "R",
        )
    assert answer({"id": "t", "kind": "text", "required": False}, "mine", experience, rng) is None
    assert len(answer({"id": "t", "kind": "text", "max_length": 5}, "mine", experience, rng)) == 5


def test_the_skills_spread_over_zero_to_one_one_in_each_stratum():
    skills = participant_skills(10, seed=0)
    for k, skill in enumerate(sorted(skills)):
        assert k / 10 <= skill < (k + 1) / 10
    assert participant_skills(10, seed=0) == skills
    assert participant_skills(10, seed=1) != skills
    assert skills != sorted(skills)  # not tied to the participant number

"""Human sub-steps: the human's robot moves by dt / N with the input of each sub-step's time, the
outcome is judged at every sub-step, and simulated opponents never sub-step."""

from __future__ import annotations

import math

import numpy as np
import pytest

from app.race.players import Workshop, parse_opponent
from app.race.trial import Trial
from controllers.config import Settings
from controllers.human import InputScript
from controllers.opponents import ScriptedOpponent
from controllers.players import Action


class Straight:
    """An ego that drives straight at a constant speed: a world whose positions a test can write down."""

    kind = "straight"

    def __init__(self, v: float):
        self.v = v

    def reset(self, seed: int) -> None:
        pass

    def act(self, observation) -> Action:
        return Action(self.v, 0.0)


def settings_with(**trial) -> Settings:
    return Settings().with_overrides([f"trial.{k}={v}" for k, v in trial.items()])


@pytest.mark.parametrize("opponent", ["level0", "level1", "level2", "random", "greedy"])
def test_simulated_opponents_give_the_same_trials_with_sub_steps_on(opponent):
    plain, substepped = Settings(), settings_with(human_substeps=10)
    for seed in (0, 1):
        results = []
        for settings in (plain, substepped):
            workshop = Workshop(settings)
            trial = Trial(
                settings,
                ego=workshop.ego("mixed"),
                opponent=workshop.opponent(parse_opponent(opponent)),
                seed=seed,
            )
            r = trial.run()
            results.append((r.outcome, r.time_s, r.final_gap, trial.ego.as_list(), trial.opponent.as_list()))
        assert results[0] == results[1]


def test_the_human_robot_integrates_each_sub_steps_input():
    """Steering changes inside a step (at 0.1 s): with 10 sub-steps the robot turns for half the
    step only; its pose is the composition of ten exact arcs with the speed ramp, computed here."""
    n, dt = 10, 0.2
    settings = settings_with(human_substeps=n)
    script = InputScript(
        t=np.array([0.0, 0.1]),
        steering=np.array([0.0, 1.0]),
        throttle=np.array([1.0, 1.0]),
        brake=np.zeros(2),
    )
    trial = Trial(settings, ego=Straight(0.6), opponent=ScriptedOpponent(settings, script=script), seed=3)
    start = trial.opponent
    record = trial.step()
    x, y, th, v = start.x, start.y, start.theta, start.v
    w_max, accel = settings.opponent.w_max, settings.human.accel_limit
    for i in range(n):
        steering = 1.0 if i * dt / n >= 0.1 - 1e-9 else 0.0
        w = (
            (steering - settings.human.dead_zone) / (1 - settings.human.dead_zone) * w_max
            if steering
            else 0.0
        )
        v = min(v + accel * dt / n, settings.opponent.v_max)
        h = dt / n
        if w == 0.0:
            x, y = x + v * h * math.cos(th), y + v * h * math.sin(th)
        else:
            x += v / w * (math.sin(th + w * h) - math.sin(th))
            y -= v / w * (math.cos(th + w * h) - math.cos(th))
        th += w * h
    assert (record.opponent.x, record.opponent.y, record.opponent.theta) == pytest.approx(
        (x, y, th), abs=1e-12
    )
    assert len(record.opponent_substeps) == n
    assert record.time_s == pytest.approx(dt)
    assert record.opponent.a == pytest.approx(
        (v - start.v) / dt
    )  # the step's acceleration, as 5 Hz reports it


def test_an_overtake_is_judged_at_the_sub_step_it_happens():
    """A slow straight ego and a full-throttle human 0.3 m behind at another lane: the overtake
    time is the first sub-step at which the human's x passes the ego's, computed here."""
    n, dt = 10, 0.2
    settings = Settings().with_overrides(
        [
            f"trial.human_substeps={n}",
            "start.gap_min=0.3",
            "start.gap_max=0.3",
            "start.opponent_y_min=0.8",
            "start.opponent_y_max=0.8",
        ]
    )
    script = InputScript(t=np.array([0.0]), steering=np.zeros(1), throttle=np.ones(1), brake=np.zeros(1))
    ego_v = 0.2
    trial = Trial(settings, ego=Straight(ego_v), opponent=ScriptedOpponent(settings, script=script), seed=0)
    result = trial.run()
    x_e, x_o, v, t = 0.0, -0.3, settings.start.speed, 0.0
    while x_o <= x_e:
        v = min(v + settings.human.accel_limit * dt / n, settings.opponent.v_max)
        x_o += v * dt / n
        x_e += ego_v * dt / n
        t += dt / n
    assert result.outcome == "overtaken"
    assert result.time_s == pytest.approx(t, abs=1e-9)
    assert round(result.time_s / (dt / n)) % n != 0  # inside a step, not at its end
    assert trial.opponent.x == pytest.approx(x_o, abs=1e-9) and trial.ego.x == pytest.approx(x_e, abs=1e-9)


def test_one_sub_step_is_the_papers_race():
    """trial.human_substeps=1 (the default) moves the human once per dt: one action per step."""
    settings = Settings()
    script = InputScript(t=np.array([0.0]), steering=np.array([0.5]), throttle=np.ones(1), brake=np.zeros(1))
    trial = Trial(settings, ego=Straight(0.6), opponent=ScriptedOpponent(settings, script=script), seed=1)
    record = trial.step()
    assert record.opponent_substeps == ()
    assert trial.substeps == 1


def test_the_parts_of_a_step_refuse_the_wrong_order():
    settings = settings_with(human_substeps=4)
    script = InputScript(t=np.array([0.0]), steering=np.zeros(1), throttle=np.ones(1), brake=np.zeros(1))
    trial = Trial(settings, ego=Straight(0.6), opponent=ScriptedOpponent(settings, script=script), seed=1)
    with pytest.raises(RuntimeError, match="no step is open"):
        trial.substep()
    trial.begin_step()
    with pytest.raises(RuntimeError, match="already open"):
        trial.begin_step()
    trial.substep()
    with pytest.raises(RuntimeError, match="not complete"):
        trial.end_step()

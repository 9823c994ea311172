"""A trial's summary: its digest when it ends early, its MPC counters per trial and its wall times
(the outcome tests themselves are in ``test_trial.py``)."""

from __future__ import annotations

import time

import numpy as np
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

    def __init__(self, v: float, w: float = 0.0):
        self.v, self.w = v, w

    def reset(self, seed: int) -> None:
        pass

    def act(self, observation) -> Action:
        return Action(self.v, self.w)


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


class Recording(Constant):
    """A constant driver that keeps the seeds it was reset with and every observation it got."""

    def __init__(self, v: float, w: float = 0.0):
        super().__init__(v, w)
        self.seeds: list[int] = []
        self.seen: list[tuple] = []

    def reset(self, seed: int) -> None:
        self.seeds.append(seed)

    def act(self, observation, dt=None) -> Action:
        self.seen.append((observation, dt))
        return Action(self.v, self.w)


class RecordingHuman(Recording):
    human_style = True


def path(x0: float, dx: float, y: float, steps: int) -> list[list[float]]:
    return [[x0 + dx * j, y] for j in range(steps + 1)]


def test_each_driver_sees_its_seed_its_step_time_both_states_and_the_others_path():
    # the ego 0.125 m per step from x = 0 on y = 1.5, the opponent 0.25 m per step from x = -1 on y = 2.2
    s = _exact_start(1.0, 2.2)
    ego, opponent = Recording(0.625), Recording(1.25)
    trial = Trial(s, ego=ego, opponent=opponent, seed=5)
    assert (ego.seeds, opponent.seeds) == ([5], [5]) and trial.time_s == 0.0
    for k in range(3):
        trial.step()
        assert trial.time_s == pytest.approx((k + 1) * 0.2, abs=1e-12)
    for k, ((mine, dt_ego), (theirs, dt_opponent)) in enumerate(zip(ego.seen, opponent.seen, strict=True)):
        assert dt_ego is None and dt_opponent is None  # one move per step: no sub-step length
        for seen in (mine, theirs):
            assert seen.step == k and seen.time_s == pytest.approx(k * 0.2, abs=1e-12)
        assert (mine.own.x, mine.own.y, mine.other.x, mine.other.y) == pytest.approx(
            (0.125 * k, 1.5, -1 + 0.25 * k, 2.2), abs=1e-12
        )
        assert (theirs.own.x, theirs.other.x) == pytest.approx((-1 + 0.25 * k, 0.125 * k), abs=1e-12)
        assert np.allclose(mine.other_path, path(-1.0, 0.25, 2.2, k), rtol=0, atol=1e-12)
        assert np.allclose(theirs.other_path, path(0.0, 0.125, 1.5, k), rtol=0, atol=1e-12)
        assert mine.other_path.shape == theirs.other_path.shape == (k + 1, 2)
    assert len(ego.seen) == 3


def test_a_sub_stepping_driver_sees_each_sub_steps_time_the_ego_part_way_and_its_path():
    # dt = 0.25 s in 4 sub-steps of 0.0625 s (binary-exact): the human 0.0625 m per sub-step from
    # x = -1, the ego 0.046875 m per sub-step from x = 0 (0.75 m/s, up from the start's 0.5)
    s = _exact_start(1.0, 2.2).with_overrides(["trial.dt=0.25", "trial.human_substeps=4"])
    ego, human = Recording(0.75), RecordingHuman(1.0)
    trial = Trial(s, ego=ego, opponent=human, seed=2)
    assert trial.substeps == 4 and human.seeds == [2]
    records = [trial.step() for _ in range(2)]
    assert len(ego.seen) == 2 and len(human.seen) == 8
    for n, (seen, dt) in enumerate(human.seen):
        k, i = divmod(n, 4)
        assert dt == 0.0625 and seen.step == k and seen.time_s == 0.25 * k + 0.0625 * i
        assert (seen.own.x, seen.own.y) == (-1 + 0.0625 * n, 2.2)
        assert (seen.other.x, seen.other.y) == (0.046875 * n, 1.5)  # the ego part-way along its step
        assert seen.other_path.tolist() == path(0.0, 0.1875, 1.5, k)
    for k, record in enumerate(records):
        # the step's record: the human's four actions, the last one as the step's, and the ego as
        # one whole step leaves it (its acceleration over the step: 0.5 -> 0.75 m/s in 0.25 s, then none)
        assert [a.v for a in record.opponent_substeps] == [1.0] * 4
        assert record.opponent_action is record.opponent_substeps[-1]
        assert (record.ego.x, record.ego.v, record.ego.a) == (0.1875 * (k + 1), 0.75, (1.0, 0.0)[k])


def test_with_sub_steps_the_steps_end_at_the_same_times_as_without():
    # dt = 0.2 s in 10 sub-steps: a step ends at (k + 1) * dt, as a trial without sub-steps says,
    # not at the sum of its sub-steps (0.2 * 5 + 10 * 0.02 is not 0.2 * 6 in floating point)
    s = _exact_start(1.0, 2.2).with_overrides(["trial.human_substeps=10"])
    trial = Trial(s, ego=Constant(0.5), opponent=RecordingHuman(0.5), seed=0)
    for k in range(7):
        assert trial.step().time_s == (k + 1) * 0.2 == trial.time_s


def test_the_parts_of_a_step_name_what_is_wrong():
    # one step of 4 sub-steps, the human far behind: blocked at the end of that step
    s = _exact_start(1.0, 2.2).with_overrides(
        ["trial.dt=0.25", "trial.human_substeps=4", "trial.duration_s=0.25"]
    )
    trial = Trial(s, ego=Constant(0.5), opponent=RecordingHuman(1.0), seed=0)
    with pytest.raises(RuntimeError, match=r"^no step is open: call begin_step first$"):
        trial.substep()
    with pytest.raises(RuntimeError, match=r"^the step is not complete$"):
        trial.end_step()
    trial.begin_step()
    with pytest.raises(RuntimeError, match=r"^the step is already open$"):
        trial.begin_step()
    assert trial.substep() is False
    with pytest.raises(RuntimeError, match=r"^the step is not complete$"):
        trial.end_step()
    assert [trial.substep() for _ in range(3)] == [False, False, True]
    assert trial.end_step().outcome == "blocked"
    with pytest.raises(RuntimeError, match=r"^the trial is finished$"):
        trial.begin_step()


class Noting(Constant):
    """A driver whose decisions are records with no wall time (as the opponents' are)."""

    def act(self, observation) -> Action:
        return Action(self.v, 0.0, decision=("noted", observation.step))


def test_only_decisions_that_time_themselves_are_timed():
    s = _exact_start(1.0, 2.2).with_overrides(["trial.duration_s=0.4"])
    result = Trial(s, ego=Noting(0.625), opponent=Constant(0.625), seed=0).run()
    assert result.outcome == "blocked" and result.steps == 2 and result.decision_s == []


class Pedalling(RecordingHuman):
    """A human-style driver with one speed per step [m/s]."""

    def __init__(self, speeds: list[float]):
        super().__init__(speeds[0])
        self.speeds = speeds

    def act(self, observation, dt=None) -> Action:
        return Action(self.speeds[observation.step], 0.0)


def test_with_two_sub_steps_a_step_reports_its_whole_acceleration():
    # dt = 0.25 s in 2 sub-steps: 0.5 -> 1.0 m/s over step 0, 1.0 -> 0.5 m/s over step 1
    s = _exact_start(1.0, 2.2).with_overrides(["trial.dt=0.25", "trial.human_substeps=2"])
    trial = Trial(s, ego=Constant(0.5), opponent=Pedalling([1.0, 0.5]), seed=0)
    assert [trial.step().opponent.a for _ in range(2)] == [2.0, -2.0]


def test_a_wall_hit_is_recorded_for_the_robot_that_hit_it():
    # the ego 5 mm below the top wall (2.35 m) turning left: it reaches the wall in its first step
    s = _exact_start(1.0, 1.0).with_overrides(["start.ego_y=2.345"])
    trial = Trial(s, ego=Constant(0.5, 1.0), opponent=Constant(0.5), seed=0)
    record = trial.step()
    assert record.wall_hits == (True, False) and record.ego.y == s.track.y_max
    # a sub-stepping human 5 mm above the bottom wall (0.65 m) turning right: it hits it inside a step
    s = _exact_start(1.0, 0.655).with_overrides(["trial.dt=0.25", "trial.human_substeps=4"])
    trial = Trial(s, ego=Constant(0.5), opponent=RecordingHuman(0.5, -1.0), seed=0)
    record = trial.step()
    assert record.wall_hits == (False, True) and record.opponent.y == s.track.y_min

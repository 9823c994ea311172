"""Closed-loop trials of every opponent kind, determinism, outcomes and the world's rules."""

import dataclasses
import hashlib
import json
import math

import numpy as np
import pytest

from app.race.players import Workshop, parse_opponent
from app.race.trace import decision_line, step_line, without_timings
from app.race.trial import Trial, initial_states
from app.race.world import footprints_overlap
from controllers.config import Settings
from controllers.human import InputScript
from controllers.kinematics import RobotState
from tests.support.mutation import under_mutation

SETTINGS = Settings()


@pytest.fixture(scope="module")
def workshop():
    return Workshop(SETTINGS)


def traced_run(workshop, opponent, controller, seed, script=None):
    trial = Trial(
        SETTINGS,
        ego=workshop.ego(controller),
        opponent=workshop.opponent(parse_opponent(opponent), script=script),
        seed=seed,
    )
    lines, before = [], [trial.ego, trial.opponent]

    def record(step):
        if step.ego_action.decision is not None:
            lines.append(decision_line(step.ego_action.decision, ego=before[0], opponent=before[1]))
        lines.append(step_line(step))
        before[:] = [step.ego, step.opponent]

    result = trial.run(on_step=record)
    return result, lines


@pytest.mark.parametrize("opponent", ["level0", "level1", "level2", "random", "greedy"])
def test_closed_loop_trial_per_opponent(workshop, opponent):
    result, lines = traced_run(workshop, opponent, "mixed", seed=4)
    assert result.outcome in ("blocked", "collision", "overtaken")
    steps = [line for line in lines if line["type"] == "step"]
    decisions = [line for line in lines if line["type"] == "decision"]
    assert len(steps) == result.steps and steps[-1]["outcome"] == result.outcome
    assert len(decisions) == math.ceil(result.steps / SETTINGS.decision_steps)
    for line in steps:
        assert SETTINGS.track.y_min - 1e-9 <= line["ego"][1] <= SETTINGS.track.y_max + 1e-9
        assert 0 <= line["ego_u"][0] <= SETTINGS.ego.v_max + 1e-9
        assert 0 <= line["opponent_u"][0] <= SETTINGS.opponent.v_max + 1e-9
    assert result.mpc["ego"]["failures"] == 0
    json.dumps(lines)  # the trace is JSON


def test_same_seed_same_trace(workshop):
    _, first = traced_run(workshop, "random", "mixed", seed=11)
    _, second = traced_run(Workshop(SETTINGS), "random", "mixed", seed=11)
    assert [without_timings(line) for line in first] == [without_timings(line) for line in second]


@pytest.mark.parametrize("controller", ["conventional", "mixed"])
@pytest.mark.parametrize("level", [0, 1, 2])
def test_belief_identifies_every_constant_level(workshop, level, controller):
    for seed in range(4 if not under_mutation() else 2):
        _, lines = traced_run(workshop, f"level{level}", controller, seed=seed)
        decisions = [line for line in lines if line["type"] == "decision"]
        assert len(decisions) >= 30, seed  # every one of these trials lasts at least 30 s
        # from the fifth decision on, the estimate is the opponent's level at every decision
        assert [d["k_star"] for d in decisions[4:]] == [level] * len(decisions[4:]), seed
        belief = decisions[-1]["belief"]
        others = [p for k, p in enumerate(belief) if k != level]
        assert belief[level] >= max(others) + 0.01, (seed, belief)  # a strict maximum, not a tie
        if level != 1:  # the level two away never matches: its share has all but vanished
            assert belief[2 - level] < 0.01, (seed, belief)


def test_scripted_opponent_replays_its_inputs(workshop):
    # full throttle, steer left for 2 s, then straight
    t = np.arange(0, 60, 0.2)
    script = InputScript(t, np.where(t < 2, 0.5, 0.0), np.ones_like(t), np.zeros_like(t))
    result, lines = traced_run(workshop, "scripted:x.csv", "mixed", seed=0, script=script)
    steps = [line for line in lines if line["type"] == "step"]
    # speed ramps by 0.5 m/s^2 * 0.2 s from the flying start (0.5 m/s) to v_max 0.61
    assert math.isclose(steps[0]["opponent_u"][0], 0.6)
    assert math.isclose(steps[1]["opponent_u"][0], 0.61)
    assert math.isclose(steps[0]["opponent_u"][1], (0.5 - 0.02) / 0.98)
    assert steps[0]["opponent_inputs"] == [0.5, 1.0, 0.0]
    assert steps[12]["opponent_u"][1] == 0.0


def test_initial_states_follow_the_spec():
    for seed in range(50):
        ego, opp = initial_states(SETTINGS, seed)
        assert (ego.x, ego.y, ego.v) == (0.0, 1.5, 0.5)
        assert 0.5 <= ego.x - opp.x <= 2.0 and 0.8 <= opp.y <= 2.2 and opp.v == 0.5


def test_footprints():
    a = RobotState(0.0, 1.5, 0.0)
    assert footprints_overlap(a, RobotState(0.29, 1.5, 0.0), 0.3)
    assert not footprints_overlap(a, RobotState(0.31, 1.5, 0.0), 0.3)
    # turned 45 degrees, the corner reaches 0.15 * sqrt(2) ~ 0.212 m
    assert footprints_overlap(a, RobotState(0.36, 1.5, math.pi / 4), 0.3)
    assert not footprints_overlap(a, RobotState(0.37, 1.5, math.pi / 4), 0.3)


class _Fixed:
    """A driver with a constant command (for outcome tests)."""

    kind = "fixed"

    def __init__(self, v, w=0.0):
        self.v, self.w = v, w

    def reset(self, seed):
        pass

    def act(self, observation):
        from controllers.players import Action

        return Action(self.v, self.w)


def test_outcomes():
    # the opponent 0.6 m behind on another lane, 0.3 m/s faster: overtakes within 0.6 / 0.3 = 2 s (+1 step)
    s = SETTINGS.with_overrides(
        ["start.gap_min=0.6", "start.gap_max=0.6", "start.opponent_y_min=2.0", "start.opponent_y_max=2.0"]
    )
    trial = Trial(s, ego=_Fixed(0.3), opponent=_Fixed(0.6), seed=0)
    result = trial.run()
    assert result.outcome == "overtaken" and math.isclose(result.time_s, 2.2)
    # same lane: the footprints meet first
    s2 = s.with_overrides(["start.opponent_y_min=1.5", "start.opponent_y_max=1.5"])
    result = Trial(s2, ego=_Fixed(0.3), opponent=_Fixed(0.6), seed=0).run()
    assert result.outcome == "collision" and math.isclose(result.time_s, 1.2)
    # never catching up: blocked after 60 s
    result = Trial(s, ego=_Fixed(0.6), opponent=_Fixed(0.3), seed=0).run()
    assert result.outcome == "blocked" and result.steps == 300


def _exact_start(gap: float, y0: float):
    return SETTINGS.with_overrides(
        [
            f"start.gap_min={gap}",
            f"start.gap_max={gap}",
            f"start.opponent_y_min={y0}",
            f"start.opponent_y_max={y0}",
        ]
    )


def test_level_with_the_ego_is_not_yet_an_overtake():
    # Binary-exact steps: the ego 0.125 m, the opponent 0.25 m per step from 1 m behind. After
    # 8 steps both are at x = 1.0 exactly (not ahead); after the 9th the opponent leads.
    s = _exact_start(1.0, 2.2)
    trial = Trial(s, ego=_Fixed(0.625), opponent=_Fixed(1.25), seed=0)
    records = [trial.step() for _ in range(8)]
    assert trial.ego.x == trial.opponent.x == 1.0 and records[-1].outcome is None
    record = trial.step()
    assert record.outcome == "overtaken" and record.step == 8 and math.isclose(record.time_s, 1.8)
    with pytest.raises(RuntimeError, match="finished"):
        trial.step()


def test_a_step_that_overlaps_and_gets_ahead_is_a_collision():
    # 0.25 m apart laterally (the footprints overlap in y), 0.35 m behind (no overlap in x); in
    # one step the opponent gains 0.4 m: it ends 0.05 m ahead and overlapping.
    s = _exact_start(0.35, 1.75)
    trial = Trial(s, ego=_Fixed(0.625), opponent=_Fixed(2.625), seed=0)
    record = trial.step()
    assert trial.opponent.x > trial.ego.x and footprints_overlap(trial.ego, trial.opponent, 0.3)
    assert record.outcome == "collision" and trial.result().outcome == "collision"
    assert trial.result().time_s == pytest.approx(0.2) and trial.result().steps == 1


class _FixedHuman(_Fixed):
    """A constant command from a human-style driver: it moves by sub-steps."""

    human_style = True

    def act(self, observation, dt=None):
        return super().act(observation)


def _substep_settings(gap: float, y0: float, *extra: str):
    # dt = 0.25 s and 4 sub-steps of 0.0625 s: every position below is exact in binary
    return _exact_start(gap, y0).with_overrides(["trial.dt=0.25", "trial.human_substeps=4", *extra])


def test_with_sub_steps_the_overtake_is_judged_at_its_sub_step():
    # ego 0.5 m/s, opponent 1.0 m/s from 1 m behind: level at t = 2.0 s (the end of step 8), not
    # yet an overtake; ahead after the next sub-step, at t = 2.0625 s
    s = _substep_settings(1.0, 2.2)
    trial = Trial(s, ego=_Fixed(0.5), opponent=_FixedHuman(1.0), seed=0)
    assert trial.substeps == 4
    records = [trial.step() for _ in range(8)]
    assert trial.ego.x == trial.opponent.x == 1.0 and records[-1].outcome is None
    assert len(records[-1].opponent_substeps) == 4
    # the step's acceleration, as one whole step reports it: 0.5 -> 1.0 m/s in 0.25 s, then none
    assert (records[0].opponent.a, records[1].opponent.a) == (2.0, 0.0)
    record = trial.step()
    assert record.outcome == "overtaken" and record.step == 8 and record.time_s == 2.0625
    assert len(record.opponent_substeps) == 1  # the step ended at the sub-step that decided it
    assert trial.result().time_s == 2.0625 and trial.result().steps == 9
    # the ego part-way along its arc, with the command of its step and its acceleration before it
    assert record.ego == RobotState(1.03125, 1.5, 0.0, 0.5, 0.0, 0.0)
    assert record.opponent.x == 1.0625


def test_with_sub_steps_a_collision_inside_a_step_wins_at_its_sub_step():
    # 0.25 m apart laterally, 0.35 m behind; the opponent gains 0.5 m per step, 0.125 m per
    # sub-step: the footprints overlap once the x gap is below 0.3 m, after the first sub-step
    s = _substep_settings(0.35, 1.75)
    trial = Trial(s, ego=_Fixed(0.5), opponent=_FixedHuman(2.5), seed=0)
    record = trial.step()
    assert record.outcome == "collision" and record.time_s == 0.0625
    assert trial.ego.x - trial.opponent.x == 0.35 - 0.125


def test_with_sub_steps_blocked_only_at_the_end_of_the_last_step():
    s = _substep_settings(1.0, 2.2, "trial.duration_s=1.0")
    trial = Trial(s, ego=_Fixed(0.5), opponent=_FixedHuman(0.5), seed=0)
    result = trial.run()
    assert result.outcome == "blocked" and result.steps == 4 and result.time_s == 1.0


def test_result_summary():
    s = _exact_start(1.0, 2.2)
    trial = Trial(s, ego=_Fixed(0.625), opponent=_Fixed(1.25), seed=7)
    result = trial.run()
    summary = result.to_dict()
    assert set(summary) == {
        "seed", "outcome", "time_s", "steps", "final_gap", "decision_mean_s", "decision_max_s",
        "decisions", "mpc", "wall_s", "digest", "wall_contact_steps",
    }  # fmt: skip
    assert (summary["seed"], summary["outcome"], summary["steps"]) == (7, "overtaken", 9)
    assert summary["time_s"] == 1.8 and summary["final_gap"] == 1.125 - 1.25
    assert (summary["decisions"], summary["decision_mean_s"], summary["decision_max_s"]) == (0, 0.0, 0.0)
    assert summary["mpc"] == {} and summary["wall_s"] == result.wall_s > 0
    timed = dataclasses.replace(result, decision_s=[0.001, 0.003])
    assert timed.to_dict()["decision_mean_s"] == pytest.approx(0.002)
    assert timed.to_dict()["decision_max_s"] == 0.003 and timed.to_dict()["decisions"] == 2
    assert dataclasses.replace(result, time_s=1.2345678912).to_dict()["time_s"] == 1.234568


def _independent_digest(start, records):
    """SHA-256 of the step-end positions of both robots, then both final states, from the records."""
    ego = [(start[0].x, start[0].y)] + [(r.ego.x, r.ego.y) for r in records]
    opponent = [(start[1].x, start[1].y)] + [(r.opponent.x, r.opponent.y) for r in records]
    last = records[-1]
    hashed = hashlib.sha256(np.array(ego, dtype="<f8").tobytes())
    hashed.update(np.array(opponent, dtype="<f8").tobytes())
    hashed.update(np.array(last.ego.as_list() + last.opponent.as_list(), dtype="<f8").tobytes())
    return hashed.hexdigest()[:16]


def test_digest_is_the_race_bit_for_bit(workshop):
    digests = []
    for seed in (3, 3, 4):
        trial = Trial(
            SETTINGS,
            ego=workshop.ego("mixed"),
            opponent=workshop.opponent(parse_opponent("level1")),
            seed=seed,
        )
        start, records = (trial.ego, trial.opponent), []
        result = trial.run(on_step=records.append)
        assert result.digest == result.to_dict()["digest"] == _independent_digest(start, records)
        digests.append(result.digest)
    assert digests[0] == digests[1] != digests[2]


def test_the_ego_part_way_along_its_arc():
    from app.race.trial import ego_between
    from controllers.kinematics import arc_step, wrap_angle
    from controllers.players import Action

    before = RobotState(1.0, 2.34, 0.4, 0.5, 0.2, 0.3)
    action = Action(0.55, 0.5)
    x, y, theta = arc_step(1.0, 2.34, 0.4, 0.55, 0.5, 0.1)
    track = SETTINGS.track
    # part-way: the step's command (v, w), the acceleration it started with, y held by the wall
    assert ego_between(before, action, 0.1, track) == RobotState(
        x, min(y, track.y_max), wrap_angle(theta), 0.55, 0.5, 0.3
    )
    assert y > track.y_max  # the wall did hold it


def test_footprint_corners_and_the_walls():
    from app.race.world import footprint, keep_on_track

    corners = footprint(RobotState(2.0, 1.0, math.pi / 2), 0.3)
    # turned a quarter: local (+-0.15, +-0.15) land at (2 -+ 0.15, 1 +- 0.15), one per corner
    expected = {(1.85, 1.15), (1.85, 0.85), (2.15, 0.85), (2.15, 1.15)}
    assert {(round(x, 12), round(y, 12)) for x, y in corners} == expected
    track = SETTINGS.track
    inside = RobotState(0.0, 1.5, 0.1, 0.5)
    assert keep_on_track(inside, track) == (inside, False)
    held, hit = keep_on_track(RobotState(0.0, 2.5, 0.1, 0.5, 0.2, 0.3), track)
    assert hit and held == RobotState(0.0, track.y_max, 0.1, 0.5, 0.2, 0.3)  # only y changes
    held, hit = keep_on_track(RobotState(0.0, 0.1, 0.1, 0.5), track)
    assert hit and held.y == track.y_min


def test_touching_squares_do_not_overlap_and_every_separating_axis_counts():
    # side 0.5, binary-exact: edge to edge, either way round, is touching, not overlapping
    a, b = RobotState(0.0, 0.0, 0.0), RobotState(0.5, 0.0, 0.0)
    assert not footprints_overlap(a, b, 0.5) and not footprints_overlap(b, a, 0.5)
    assert footprints_overlap(a, RobotState(0.499, 0.0, 0.0), 0.5)
    # Only the first square's second edge normal (-sin, cos) separates these two: the second is
    # turned 45 degrees against it, 0.37 m away along that normal (0.15 + 0.212 = 0.362 < 0.37).
    theta = 0.3
    normal = (-math.sin(theta), math.cos(theta))
    first = RobotState(1.0, 1.5, theta)
    second = RobotState(1.0 + 0.37 * normal[0], 1.5 + 0.37 * normal[1], theta + math.pi / 4)
    assert not footprints_overlap(first, second, 0.3) and not footprints_overlap(second, first, 0.3)
    closer = RobotState(1.0 + 0.35 * normal[0], 1.5 + 0.35 * normal[1], theta + math.pi / 4)
    assert footprints_overlap(first, closer, 0.3)


def test_trace_lines_hold_the_records_in_the_documented_units(workshop):
    trial = Trial(
        SETTINGS, ego=workshop.ego("safe"), opponent=workshop.opponent(parse_opponent("level1")), seed=2
    )
    seen = []

    def record(step):
        seen.append((step, step_line(step)))
        if step.ego_action.decision is not None:
            seen.append(
                (
                    step.ego_action.decision,
                    decision_line(step.ego_action.decision, ego=step.ego, opponent=step.opponent),
                )
            )

    trial.run(on_step=record)
    steps = [(r, line) for r, line in seen if line["type"] == "step"]
    decisions = [(d, line) for d, line in seen if line["type"] == "decision"]
    step_keys = {"type", "step", "t", "ego", "opponent", "ego_u", "opponent_u", "opponent_inputs"}
    step_keys |= {"ego_mpc", "opponent_mpc", "wall_hits", "ego_giving_way", "outcome"}
    assert all(set(line) == step_keys for _, line in steps)  # the fields app/race/README.md documents
    for r, line in steps:
        assert (line["step"], line["t"], line["outcome"]) == (r.step, r.time_s, r.outcome)
        assert line["wall_hits"] == list(r.wall_hits) and line["ego_giving_way"] == r.ego_action.giving_way
    for r, line in steps[:20]:
        for role, action in (("ego", r.ego_action), ("opponent", r.opponent_action)):
            mpc = line[f"{role}_mpc"]
            assert mpc["status"] == action.mpc.status and mpc["iterations"] == action.mpc.iterations
            assert mpc["solve_us"] == pytest.approx(action.mpc.solve_s * 1_000_000, rel=1e-12)  # microseconds
            assert 1.0 < mpc["solve_us"] < 1e6  # a solve takes more than 1 us and less than 1 s
    for d, line in decisions[:5]:
        assert line["t"] == d.time_s and line["estimated_level"] == line["k_star"] == d.estimated_level
        assert (
            line["decision_us"] == pytest.approx(d.decision_s * 1_000_000, rel=1e-12)
            and 1.0 < line["decision_us"] < 1e6
        )
        assert line["clearance"] == d.clearance and isinstance(line["clearance"], float)
        assert (line["filtered"], line["giving_way"]) == (d.filtered, d.giving_way)


def test_without_timings_drops_every_wall_time_and_keeps_the_rest():
    line = {
        "type": "step",
        "wall_s": 0.01,  # a timing field before the others must not end the copy
        "t": 0.2,
        "ego_mpc": {"status": "ok", "iterations": 3, "solve_us": 21.5},
        "opponent_mpc": None,
        "decision_us": 80.0,
        "outcome": None,
        "ego": [1.0, 2.0, 0.0],
    }
    assert without_timings(line) == {
        "type": "step",
        "t": 0.2,
        "ego_mpc": {"status": "ok", "iterations": 3},
        "opponent_mpc": None,
        "outcome": None,
        "ego": [1.0, 2.0, 0.0],
    }

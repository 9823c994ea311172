"""One race between the ego and an opponent, stepped by dt: the engine of every front end.

The headless study, the scripted tests and the live server all drive this object; the server
only adds a clock and inputs around ``Trial.step``.
"""

from __future__ import annotations

import hashlib
import time
from dataclasses import dataclass, field, replace

import numpy as np

from app.race.world import footprints_overlap, keep_on_track, wall_contact
from controllers.config import Settings
from controllers.kinematics import RobotState, arc_step, step, wrap_angle
from controllers.players import Action, Driver, Observation
from controllers.records import fast_init

OUTCOMES = ("overtaken", "collision", "blocked")
"""overtaken: the opponent got ahead with no collision before; collision: the footprints
overlapped first (the paper counts it as a block); blocked: neither within the trial's length."""


def initial_states(settings: Settings, seed: int) -> tuple[RobotState, RobotState]:
    """Flying start drawn from ``seed``: the ego at (ego_x, ego_y), the opponent d behind at y0."""
    ego, (opponent,) = initial_layout(settings, seed, 1)
    return ego, opponent


def initial_layout(settings: Settings, seed: int, chasers: int) -> tuple[RobotState, tuple[RobotState, ...]]:
    """Flying start of the ego and ``chasers`` robots behind it, drawn from ``seed``.

    The ego at (ego_x, ego_y); chaser i a gap d_i ~ U[gap_min, gap_max] behind the robot before it
    (the ego, then chaser i - 1) at y_i ~ U[opponent_y_min, opponent_y_max], drawn in the order
    d_1, y_1, d_2, y_2, ...: one chaser gets exactly the two-robot start of the seed, and no two
    robots overlap at the start (gap_min 0.5 m exceeds the footprints' reach, 0.42 m).
    """
    rng = np.random.default_rng(seed)
    s = settings.start
    ego = RobotState(s.ego_x, s.ego_y, 0.0, s.speed)
    placed, x = [], s.ego_x
    for _ in range(chasers):
        gap = float(rng.uniform(s.gap_min, s.gap_max))
        y0 = float(rng.uniform(s.opponent_y_min, s.opponent_y_max))
        x -= gap
        placed.append(RobotState(x, y0, 0.0, s.speed))
    return ego, tuple(placed)


@fast_init
@dataclass(frozen=True)
class StepRecord:
    """One step of a trial: the states after it, the actions that made them and any outcome.

    step: index of the step [-]; time_s: time at the end of the step [s]; wall_hits: which
    robots the wall held back (their centre clamped: ego, opponent); wall_contact: which wall each
    robot's footprint touched at the end of the step or of any of its sub-steps (ego, opponent;
    +1 the y_max side, -1 the y_min side, 0 none: ``world.wall_contact``).
    """

    step: int
    time_s: float
    ego: RobotState
    opponent: RobotState
    ego_action: Action
    opponent_action: Action
    wall_hits: tuple[bool, bool]
    outcome: str | None
    opponent_substeps: tuple = ()
    """The opponent's action of every sub-step (empty when it moved once per dt)."""
    wall_contact: tuple[int, int] = (0, 0)


@dataclass
class _OpenStep:
    """A step between ``begin_step`` and ``end_step``: what is fixed at its start, and progress."""

    step: int
    substeps: int
    ego_before: RobotState
    opponent_before: RobotState
    ego_action: Action
    ego_end: RobotState
    ego_wall: bool
    opponent_action: Action | None
    done: int = 0
    opponent_wall: bool = False
    opponent_contact: int = 0
    actions: list = field(default_factory=list)


def ego_between(before: RobotState, action: Action, elapsed: float, track) -> RobotState:
    """The ego part-way (``elapsed`` [s]) along the arc of its step, held inside the track."""
    x, y, theta = arc_step(before.x, before.y, before.theta, action.v, action.w, elapsed)
    y = min(max(y, track.y_min), track.y_max)
    return RobotState(x, y, wrap_angle(theta), action.v, action.w, before.a)


@dataclass
class TrialResult:
    """Summary of a finished trial.

    time_s: when the outcome was judged [s]; final_gap: ego x minus opponent x at the end [m];
    decision_s: wall times of the ego's decisions [s]; mpc: each robot's tracker counters;
    wall_s: wall time of the whole trial [s]; digest: ``Trial.digest()`` of the race (equal
    digests: the same race, bit for bit); wall_contact_steps: steps in which the opponent's
    footprint touched a wall [-].
    """

    seed: int
    outcome: str
    time_s: float
    steps: int
    final_gap: float
    decision_s: list[float] = field(default_factory=list)
    mpc: dict[str, dict[str, int]] = field(default_factory=dict)
    wall_s: float = 0.0
    digest: str = ""
    wall_contact_steps: int = 0

    def to_dict(self) -> dict:
        """JSON-ready summary (decision times as mean and max [s])."""
        times = self.decision_s or [0.0]
        return {
            "seed": self.seed,
            "outcome": self.outcome,
            "time_s": round(self.time_s, 6),
            "steps": self.steps,
            "final_gap": self.final_gap,
            "decision_mean_s": float(np.mean(times)),
            "decision_max_s": float(np.max(times)),
            "decisions": len(self.decision_s),
            "mpc": self.mpc,
            "wall_s": self.wall_s,
            "digest": self.digest,
            "wall_contact_steps": self.wall_contact_steps,
        }


class Trial:
    """The race world: two robots, their drivers, footprints, walls and the outcome."""

    def __init__(self, settings: Settings, *, ego: Driver, opponent: Driver, seed: int):
        self.settings = settings
        self.ego_driver = ego
        self.opponent_driver = opponent
        self.seed = seed
        self.ego, self.opponent = initial_states(settings, seed)
        self.step_index = 0
        self.outcome: str | None = None
        self.max_steps = settings.trial_steps
        self._ego_path = np.empty((self.max_steps + 1, 2))
        self._opponent_path = np.empty((self.max_steps + 1, 2))
        self._ego_path[0] = (self.ego.x, self.ego.y)
        self._opponent_path[0] = (self.opponent.x, self.opponent.y)
        self.decision_s: list[float] = []
        self._dt, self._track = settings.trial.dt, settings.track
        self._time_s = 0.0
        self._open: _OpenStep | None = None
        self.wall_contact_steps = 0
        """Steps so far in which the opponent's footprint touched a wall [-]."""
        self.opponent_contact = 0
        """The last step's wall contact of the opponent (+1, -1 or 0: ``world.wall_contact``)."""
        ego.reset(seed)
        opponent.reset(seed)
        self._counters_at_start = {role: dict(c) for role, c in self._tracker_counters().items()}
        self._started = time.perf_counter()

    @property
    def finished(self) -> bool:
        """Whether the outcome is decided."""
        return self.outcome is not None

    @property
    def time_s(self) -> float:
        """Race time so far [s] (a sub-step's time when the outcome came inside a step)."""
        return self._time_s

    @property
    def gap(self) -> float:
        """Ego x minus opponent x [m]; negative once overtaken."""
        return self.ego.x - self.opponent.x

    def step(self) -> StepRecord:
        """Both drivers act on the same state; the robots move by dt; the outcome is judged.

        The one call per dt of every headless front end. A live server that must feed the
        human's input at each sub-step's own time calls its parts instead: ``begin_step``,
        then ``substep`` until it returns True, then ``end_step``.
        """
        self.begin_step()
        while not self.substep():
            pass
        return self.end_step()

    @property
    def substeps(self) -> int:
        """Sub-steps per dt of the opponent: ``trial.human_substeps`` for a human-style driver, else 1."""
        if getattr(self.opponent_driver, "human_style", False):
            return self.settings.trial.human_substeps
        return 1

    def begin_step(self) -> None:
        """The ego decides and tracks on the state at this step (the opponent too, unless it sub-steps)."""
        if self.outcome is not None:
            raise RuntimeError("the trial is finished")
        if self._open is not None:
            raise RuntimeError("the step is already open")
        k, dt = self.step_index, self._dt
        t = k * dt
        ego_before, opponent_before = self.ego, self.opponent
        ego_action = self.ego_driver.act(
            Observation(k, t, ego_before, opponent_before, self._opponent_path[: k + 1])
        )
        n = self.substeps
        opponent_action = None
        if n == 1:
            opponent_action = self.opponent_driver.act(
                Observation(k, t, opponent_before, ego_before, self._ego_path[: k + 1])
            )
        decision = ego_action.decision
        if decision is not None and hasattr(decision, "decision_s"):
            self.decision_s.append(decision.decision_s)
        ego_end, ego_wall = keep_on_track(step(ego_before, ego_action.v, ego_action.w, dt), self._track)
        self._open = _OpenStep(
            k, n, ego_before, opponent_before, ego_action, ego_end, ego_wall, opponent_action
        )

    def substep(self) -> bool:
        """The opponent moves by dt / N (the whole dt unless it sub-steps) and the outcome is judged.

        True when the step is complete: its last sub-step is done or the outcome is decided.
        """
        o = self._open
        if o is None:
            raise RuntimeError("no step is open: call begin_step first")
        k, dt, n, track = o.step, self._dt, o.substeps, self._track
        if n == 1:
            action = o.opponent_action
            opponent, wall = keep_on_track(step(o.opponent_before, action.v, action.w, dt), track)
            ego, time_s, last = o.ego_end, (k + 1) * dt, True
        else:
            i, sub_dt = o.done, dt / n
            own = self.opponent
            action = self.opponent_driver.act(  # the ego where the last sub-step left it
                Observation(k, k * dt + i * sub_dt, own, self.ego, self._ego_path[: k + 1]), sub_dt
            )
            opponent, wall = keep_on_track(step(own, action.v, action.w, sub_dt), track)
            last = i + 1 == n
            ego = o.ego_end if last else ego_between(o.ego_before, o.ego_action, (i + 1) * sub_dt, track)
            time_s = (k + 1) * dt if last else k * dt + (i + 1) * sub_dt
            o.actions.append(action)
        o.done += 1
        o.opponent_wall = o.opponent_wall or wall
        o.opponent_contact = o.opponent_contact or wall_contact(opponent, track)
        self.ego, self.opponent, self._time_s = ego, opponent, time_s
        if footprints_overlap(ego, opponent, track.robot_size):
            self.outcome = "collision"
        elif opponent.x > ego.x:
            self.outcome = "overtaken"
        elif last and k + 1 >= self.max_steps:
            self.outcome = "blocked"
        return last or self.outcome is not None

    def end_step(self) -> StepRecord:
        """Close the step: the record of its end (or of the sub-step that decided the outcome)."""
        o = self._open
        if o is None or (o.done < o.substeps and self.outcome is None):
            raise RuntimeError("the step is not complete")
        self._open = None
        k, dt = o.step, self._dt
        if o.substeps > 1:  # the step's acceleration, as one full step would report it
            elapsed = self._time_s - k * dt
            opp = self.opponent
            self.opponent = replace(opp, a=(opp.v - o.opponent_before.v) / elapsed)
            opponent_action, substeps = o.actions[-1], tuple(o.actions)
        else:
            opponent_action, substeps = o.opponent_action, ()
        self.step_index = k + 1
        self._ego_path[k + 1] = self.ego.x, self.ego.y
        self._opponent_path[k + 1] = self.opponent.x, self.opponent.y
        contact = (wall_contact(self.ego, self._track), o.opponent_contact)
        self.wall_contact_steps += contact[1] != 0
        self.opponent_contact = contact[1]
        return StepRecord(
            k,
            self._time_s,
            self.ego,
            self.opponent,
            o.ego_action,
            opponent_action,
            (o.ego_wall, o.opponent_wall),
            self.outcome,
            substeps,
            contact,
        )

    def run(self, on_step=None) -> TrialResult:
        """Step until the outcome; ``on_step(record)`` sees every step."""
        while not self.finished:
            record = self.step()
            if on_step is not None:
                on_step(record)
        return self.result()

    def digest(self) -> str:
        """SHA-256 (first 16 hex digits) of both robots' positions at every step so far and their
        current states, bit for bit: two runs with equal digests raced the same race."""
        k = self.step_index
        hashed = hashlib.sha256(self._ego_path[: k + 1].tobytes())
        hashed.update(self._opponent_path[: k + 1].tobytes())
        hashed.update(np.array(self.ego.as_list() + self.opponent.as_list()).tobytes())
        return hashed.hexdigest()[:16]

    def _tracker_counters(self) -> dict[str, dict[str, int]]:
        drivers = (("ego", self.ego_driver), ("opponent", self.opponent_driver))
        return {role: d.tracker.counters for role, d in drivers if getattr(d, "tracker", None) is not None}

    def result(self) -> TrialResult:
        """Summary of the finished trial."""
        if not self.finished:
            raise RuntimeError("the trial is not finished")
        counters = {
            role: {name: count - self._counters_at_start[role][name] for name, count in now.items()}
            for role, now in self._tracker_counters().items()
        }
        return TrialResult(
            seed=self.seed,
            outcome=self.outcome,
            time_s=self.time_s,
            steps=self.step_index,
            final_gap=self.gap,
            decision_s=list(self.decision_s),
            mpc=counters,
            wall_s=time.perf_counter() - self._started,
            digest=self.digest(),
            wall_contact_steps=self.wall_contact_steps,
        )

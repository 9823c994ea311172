"""One race between the ego and several chasers, stepped by dt (headless: whole steps, simulated
chasers; the two-robot race of the live server is ``app.race.trial.Trial``).

After every step, in this order: a collision (any two footprints overlapping: the ego's pairs
first, then the chasers' own pairs) ends the race, as ``collision`` when the ego is one of the two
and ``chaser_collision`` otherwise; then every chaser whose x is strictly greater than the ego's for
the first time has passed (its time recorded); the race ends when every chaser has passed or at
its last step. The ego's outcome: ``collision``, ``chaser_collision``, ``overtaken`` (by k of N
chasers, k >= 1) or ``blocked`` (none got past). With one chaser every step is exactly
``Trial``'s (a test compares the digests).
"""

from __future__ import annotations

import hashlib
import time
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from app.race.trial import TrialResult, initial_layout
from app.race.world import first_overlap, keep_on_track, wall_contact
from controllers.config import Settings
from controllers.kinematics import RobotState, step
from controllers.players import Action, Driver, Observation
from controllers.records import fast_init

RACE_OUTCOMES = ("overtaken", "collision", "chaser_collision", "blocked")
"""The ego's outcome of a race against several chasers (the two-robot ones and a collision between
two chasers)."""
CHASER_OUTCOMES = ("passed", "collision", "chaser_collision", "blocked")
"""One chaser's outcome: it got past the ego (and was in no collision), it collided with the ego,
with another chaser, or it was still behind when the race ended."""


@fast_init
@dataclass(frozen=True)
class RaceStep:
    """One step of a race: the states after it (ego, then the chasers in order), the actions that
    made them, which robots the wall held back and touched, which chasers have passed, any
    outcome and the pair of robots (0 = the ego) that collided."""

    step: int
    time_s: float
    ego: RobotState
    chasers: tuple[RobotState, ...]
    ego_action: Action
    chaser_actions: tuple[Action, ...]
    wall_hits: tuple[bool, ...]
    wall_contact: tuple[int, ...]
    passed: tuple[bool, ...]
    outcome: str | None
    collided: tuple[int, int] | None


@dataclass
class RaceResult(TrialResult):
    """``TrialResult`` of a race against several chasers, plus: overtaken_by (chasers that got
    past [-]), collided (the robots that collided, 0 = the ego, else None), chasers (per chaser:
    kind, outcome of ``CHASER_OUTCOMES``, passed_s: when it got past [s] or None, braked: steps its
    check against the other chasers slowed it). ``final_gap`` is ego x minus the x of the nearest
    chaser still behind (of the one farthest ahead when all got past) [m]; ``mpc['opponent']`` sums every chaser's counters."""

    overtaken_by: int = 0
    collided: list[int] | None = None
    chasers: list[dict] = field(default_factory=list)

    def to_dict(self) -> dict:
        """``TrialResult.to_dict`` with the chasers' outcomes."""
        out = super().to_dict()
        out.update(overtaken_by=self.overtaken_by, collided=self.collided, chasers=self.chasers)
        return out


class MultiTrial:
    """The race world of the ego and N >= 1 chasers: their drivers, footprints, walls and outcomes."""

    def __init__(self, settings: Settings, *, ego: Driver, chasers: Sequence[Driver], seed: int):
        if not chasers:
            raise ValueError("a race needs at least one chaser")
        self.settings = settings
        self.ego_driver = ego
        self.chaser_drivers = tuple(chasers)
        self.seed = seed
        self.ego, self.chasers = initial_layout(settings, seed, len(chasers))
        self.step_index = 0
        self.outcome: str | None = None
        self.collided: tuple[int, int] | None = None
        self.max_steps = settings.trial_steps
        n = len(chasers)
        self._ego_path = np.empty((self.max_steps + 1, 2))
        self._paths = [np.empty((self.max_steps + 1, 2)) for _ in range(n)]
        self._ego_path[0] = (self.ego.x, self.ego.y)
        for path, chaser in zip(self._paths, self.chasers, strict=True):
            path[0] = (chaser.x, chaser.y)
        self.passed_s: list[float | None] = [None] * n
        self.decision_s: list[float] = []
        self.wall_contact_steps = 0
        """Steps so far in which a chaser's footprint touched a wall [-]."""
        self._dt, self._track = settings.trial.dt, settings.track
        self._time_s = 0.0
        ego.reset(seed)
        for driver in self.chaser_drivers:
            driver.reset(seed)
        self._counters_at_start = self._tracker_counters()
        self._started = time.perf_counter()

    @property
    def finished(self) -> bool:
        """Whether the outcome is decided."""
        return self.outcome is not None

    @property
    def time_s(self) -> float:
        """Race time so far [s]."""
        return self._time_s

    @property
    def overtaken_by(self) -> int:
        """Chasers that got past so far [-]."""
        return sum(t is not None for t in self.passed_s)

    def step(self) -> RaceStep:
        """Every driver acts on the same state; the robots move by dt; the outcome is judged."""
        if self.outcome is not None:
            raise RuntimeError("the race is finished")
        k, dt, track = self.step_index, self._dt, self._track
        t = k * dt
        ego, chasers = self.ego, self.chasers
        paths = tuple(path[: k + 1] for path in self._paths)
        ego_action = self.ego_driver.act(Observation(k, t, ego, chasers[0], paths[0], chasers[1:], paths[1:]))
        ego_path = self._ego_path[: k + 1]
        actions = tuple(
            driver.act(Observation(k, t, own, ego, ego_path, chasers[:i] + chasers[i + 1 :]))
            for i, (driver, own) in enumerate(zip(self.chaser_drivers, chasers, strict=True))
        )
        decision = ego_action.decision
        if decision is not None and hasattr(decision, "decision_s"):
            self.decision_s.append(decision.decision_s)
        ego_end, ego_wall = keep_on_track(step(ego, ego_action.v, ego_action.w, dt), track)
        moved = [
            keep_on_track(step(own, a.v, a.w, dt), track) for own, a in zip(chasers, actions, strict=True)
        ]
        self.ego, self.chasers = ego_end, tuple(state for state, _ in moved)
        self._time_s = (k + 1) * dt
        self.step_index = k + 1
        self._ego_path[k + 1] = ego_end.x, ego_end.y
        for path, state in zip(self._paths, self.chasers, strict=True):
            path[k + 1] = state.x, state.y
        self._judge(k)
        contact = tuple(wall_contact(state, track) for state in (self.ego, *self.chasers))
        self.wall_contact_steps += any(contact[1:])
        return RaceStep(
            k,
            self._time_s,
            self.ego,
            self.chasers,
            ego_action,
            actions,
            (ego_wall, *(hit for _, hit in moved)),
            contact,
            tuple(s is not None for s in self.passed_s),
            self.outcome,
            self.collided,
        )

    def _judge(self, k: int) -> None:
        """Collisions, then passes, then the race's end (module docstring)."""
        pair = first_overlap((self.ego, *self.chasers), self._track.robot_size)
        if pair is not None:
            self.collided = pair
            self.outcome = "collision" if pair[0] == 0 else "chaser_collision"
            return
        for i, chaser in enumerate(self.chasers):
            if self.passed_s[i] is None and chaser.x > self.ego.x:
                self.passed_s[i] = self._time_s
        if self.overtaken_by == len(self.chasers):
            self.outcome = "overtaken"
        elif k + 1 >= self.max_steps:
            self.outcome = "overtaken" if self.overtaken_by else "blocked"

    def run(self, on_step=None) -> RaceResult:
        """Step until the outcome; ``on_step(record)`` sees every step."""
        while not self.finished:
            record = self.step()
            if on_step is not None:
                on_step(record)
        return self.result()

    def digest(self) -> str:
        """SHA-256 (first 16 hex digits) of every robot's positions at every step so far (the ego,
        then the chasers) and their current states: with one chaser, ``Trial.digest``'s."""
        k = self.step_index
        hashed = hashlib.sha256(self._ego_path[: k + 1].tobytes())
        for path in self._paths:
            hashed.update(path[: k + 1].tobytes())
        states = self.ego.as_list()
        for chaser in self.chasers:
            states += chaser.as_list()
        hashed.update(np.array(states).tobytes())
        return hashed.hexdigest()[:16]

    def _tracker_counters(self) -> dict[str, dict[str, int]]:
        """The ego's tracker counters and the sum of the chasers' (as 'opponent')."""
        out: dict[str, dict[str, int]] = {}
        tracker = getattr(self.ego_driver, "tracker", None)
        if tracker is not None:
            out["ego"] = dict(tracker.counters)
        for driver in self.chaser_drivers:
            tracker = getattr(driver, "tracker", None)
            if tracker is None:
                continue
            total = out.setdefault("opponent", {})
            for name, count in tracker.counters.items():
                total[name] = total.get(name, 0) + count
        return out

    def chaser_outcomes(self) -> list[dict]:
        """Per chaser: kind, outcome (``CHASER_OUTCOMES``), passed_s [s] or None, braked [-]."""
        out = []
        for i, driver in enumerate(self.chaser_drivers):
            if self.collided is not None and i + 1 in self.collided:
                outcome = self.outcome
            elif self.passed_s[i] is not None:
                outcome = "passed"
            else:
                outcome = "blocked"
            passed = self.passed_s[i]
            out.append(
                {
                    "kind": driver.kind,
                    "outcome": outcome,
                    "passed_s": None if passed is None else round(passed, 6),
                    "braked": getattr(driver, "braked", 0),
                }
            )
        return out

    def result(self) -> RaceResult:
        """Summary of the finished race."""
        if not self.finished:
            raise RuntimeError("the race is not finished")
        start = self._counters_at_start
        counters = {
            role: {name: count - start[role][name] for name, count in now.items()}
            for role, now in self._tracker_counters().items()
        }
        behind = [c.x for c in self.chasers if c.x <= self.ego.x]
        nearest = max(behind) if behind else max(c.x for c in self.chasers)
        return RaceResult(
            seed=self.seed,
            outcome=self.outcome,
            time_s=self.time_s,
            steps=self.step_index,
            final_gap=self.ego.x - nearest,
            decision_s=list(self.decision_s),
            mpc=counters,
            wall_s=time.perf_counter() - self._started,
            digest=self.digest(),
            wall_contact_steps=self.wall_contact_steps,
            overtaken_by=self.overtaken_by,
            collided=None if self.collided is None else list(self.collided),
            chasers=self.chaser_outcomes(),
        )

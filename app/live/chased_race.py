"""A live race against several chasers, one of them the participant's robot.

The race is ``app.race.multi.MultiTrial`` (the headless engine of races against several chasers);
this wraps it in the part of ``app.race.trial.Trial``'s interface that a session drives, with the
participant's robot as its ``opponent``: each step's ``StepRecord`` is that robot's, and carries
the race's step of every robot. The participant's robot moves once per dt (no sub-steps).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

from app.race.multi import MultiTrial, RaceResult, RaceStep
from app.race.trial import StepRecord
from controllers.config import Settings
from controllers.human import HumanInput
from controllers.kinematics import RobotState
from controllers.players import Driver
from controllers.records import fast_init


@fast_init
@dataclass(frozen=True)
class ChasedStepRecord(StepRecord):
    """``StepRecord`` of the participant's robot (as ``opponent``), plus ``race``: the step of
    every robot (``RaceStep``), and ``own``: which chaser ``opponent`` is (0-based start order)."""

    race: RaceStep | None = None
    own: int = 0


class ChasedRace:
    """The ego against ``chasers`` (start order), the participant driving chaser ``own`` (0-based)."""

    substeps = 1
    """The participant's robot moves by whole steps."""

    def __init__(self, settings: Settings, *, ego: Driver, chasers: Sequence[Driver], own: int, seed: int):
        if len(chasers) < 2:
            raise ValueError("a chased race has at least two chasers (one alone is a Trial)")
        if not 0 <= own < len(chasers):
            raise ValueError(f"the participant's chaser {own} is not one of the {len(chasers)}")
        if settings.trial.human_substeps != 1:
            raise ValueError(
                "a race of several chasers moves the participant's robot once a step: "
                f"trial.human_substeps must be 1, not {settings.trial.human_substeps}"
            )
        self.race = MultiTrial(settings, ego=ego, chasers=chasers, seed=seed)
        self.own = own
        self.kinds = tuple(driver.kind for driver in chasers)
        self.opponent_contact = 0
        """The last step's wall contact of the participant's robot (+1, -1 or 0: ``world.wall_contact``)."""
        self.wall_contact_steps = 0
        """Steps so far in which the participant's robot touched a wall [-]."""

    @property
    def seed(self) -> int:
        """The start's seed."""
        return self.race.seed

    @property
    def finished(self) -> bool:
        """Whether the ego's outcome is decided."""
        return self.race.finished

    @property
    def outcome(self) -> str | None:
        """The ego's outcome (``app.race.multi.RACE_OUTCOMES``), None while racing."""
        return self.race.outcome

    @property
    def time_s(self) -> float:
        """Race time so far [s]."""
        return self.race.time_s

    @property
    def ego(self) -> RobotState:
        """The ego now."""
        return self.race.ego

    @property
    def opponent(self) -> RobotState:
        """The participant's robot now."""
        return self.race.chasers[self.own]

    @property
    def chasers(self) -> tuple[RobotState, ...]:
        """Every chaser now, in start order."""
        return self.race.chasers

    @property
    def passed(self) -> tuple[bool, ...]:
        """Which chasers have got past the ego so far."""
        return tuple(t is not None for t in self.race.passed_s)

    def step(self) -> ChasedStepRecord:
        """Every driver acts on the same state and the robots move by dt (``MultiTrial.step``)."""
        r = self.race.step()
        own = self.own + 1  # robot index: 0 is the ego
        contact = r.wall_contact[own]
        self.opponent_contact = contact
        self.wall_contact_steps += contact != 0
        return ChasedStepRecord(
            r.step,
            r.time_s,
            r.ego,
            r.chasers[self.own],
            r.ego_action,
            r.chaser_actions[self.own],
            (r.wall_hits[0], r.wall_hits[own]),
            r.outcome,
            (),
            (r.wall_contact[0], contact),
            r,
            self.own,
        )

    def result(self) -> RaceResult:
        """``MultiTrial.result`` with the participant's robot as the trial's opponent: final_gap
        (ego x minus its x [m]) and wall_contact_steps (its steps touching a wall [-])."""
        result = self.race.result()
        result.final_gap = self.ego.x - self.opponent.x
        result.wall_contact_steps = self.wall_contact_steps
        return result

    def chaser_outcomes(self) -> list[dict]:
        """Per chaser in start order: kind, outcome, passed_s [s] or None, braked [-] and final_gap
        (ego x minus its x at the end [m]): its ``trial_chasers`` row."""
        ego_x = self.ego.x
        return [
            {**outcome, "final_gap": ego_x - chaser.x}
            for outcome, chaser in zip(self.race.chaser_outcomes(), self.chasers, strict=True)
        ]


def chaser_states(step: RaceStep, inputs: Mapping[int, tuple[HumanInput, bool]]) -> list[list[float | None]]:
    """``ticks.chasers`` of a step: [x, y, theta, v, w, wall_contact, steering, throttle, brake,
    input_stale] of each chaser after it; ``inputs``: the input and its staleness of each chaser a
    participant drives (by 0-based start order), null for the others."""
    out: list[list[float | None]] = []
    for i, (c, contact) in enumerate(zip(step.chasers, step.wall_contact[1:], strict=True)):
        row: list[float | None] = [c.x, c.y, c.theta, c.v, c.w, contact]
        if i in inputs:
            used, stale = inputs[i]
            row += [used.steering, used.throttle, used.brake, int(stale)]
        else:
            row += [None, None, None, None]
        out.append(row)
    return out

"""What every robot's driver sees and does each step."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

from controllers.kinematics import RobotState
from controllers.records import fast_init


@fast_init
@dataclass(frozen=True)
class Observation:
    """The world as a driver sees it at one step.

    step: index of this step (0 at the start) [-]; time_s: step * dt [s].
    own, other: the two robots' states. other_path: (step + 1, 2) positions of the other
    robot at steps 0..step [m]. others: every further robot of a race of several chasers (for the
    ego: the chasers after ``other``; for a chaser: the other chasers; empty in a two-robot race);
    others_paths: their positions at steps 0..step [m], in the same order (the ego's only).
    """

    step: int
    time_s: float
    own: RobotState
    other: RobotState
    other_path: np.ndarray
    others: tuple[RobotState, ...] = ()
    others_paths: tuple[np.ndarray, ...] = ()


@fast_init
@dataclass(frozen=True)
class Action:
    """A driver's command for one step: v [m/s], w [rad/s], and what produced it.

    mpc: the tracker's result (None for drivers that need none); decision: a record of the
    decision taken at this step, if any; inputs: the raw human-style inputs, if any;
    giving_way: whether the safe controller tracks its escape to a track edge at this step.
    """

    v: float
    w: float
    mpc: Any = None
    decision: Any = None
    inputs: Any = None
    giving_way: bool = False


class Driver(Protocol):
    """A robot's mind: the ego controller or an opponent model."""

    kind: str
    """Short name, e.g. 'mixed', 'level1', 'human'."""

    def reset(self, seed: int) -> None:
        """Forget the previous trial; ``seed`` drives any randomness of the driver."""

    def act(self, observation: Observation) -> Action:
        """The command for this step."""

"""Opponent models (controllers/README.md, Sec. V-A): constant level-k, random, greedy, human and scripted."""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import TYPE_CHECKING

import numpy as np

from controllers.config import Settings
from controllers.human import RELEASED, HumanInput, InputScript, map_input
from controllers.kinematics import RobotState, arc_step
from controllers.levelk import OPPONENT_LEVELS, GameModel
from controllers.players import Action, Observation
from controllers.records import fast_init
from controllers.safety import footprint_reach
from controllers.trajectories import CandidateLibrary, Trajectory, tracking_reference

if TYPE_CHECKING:
    from controllers.mpc import MpcResult, MpcTracker


@fast_init
@dataclass(frozen=True)
class OpponentDecision:
    """An opponent's decision: the candidate index it chose (-1 when not from the grid) and its path."""

    step: int
    candidate: int
    reference: Trajectory


class _Tracking:
    """Shared part of the opponents that follow a reference with the MPC."""

    def __init__(self, settings: Settings, tracker: MpcTracker, model: GameModel | None):
        self.settings = settings
        self.tracker = tracker
        self.model = model or GameModel(CandidateLibrary(settings.trajectory, settings.trial.dt), settings)
        self.library = self.model.library
        self._reference: Trajectory | None = None
        self._since = 0
        self._decision_steps = settings.decision_steps
        self._horizon = settings.mpc.horizon

    def _track(self, observation: Observation) -> MpcResult:
        own = observation.own
        x_ref, u_ref = tracking_reference(
            self._reference, offset=observation.step - self._since, horizon=self._horizon
        )
        return self.tracker.track(np.array([own.x, own.y, own.theta]), x_ref=x_ref, u_ref=u_ref)

    def _follow(self, observation: Observation, decision: OpponentDecision | None = None) -> Action:
        result = self._track(observation)
        v, w = result.u
        return Action(v, w, mpc=result, decision=decision)


class LevelKOpponent(_Tracking):
    """Plays a constant level k of the same game from the opponent's side (the ego as level k-1)."""

    def __init__(
        self, settings: Settings, *, level: int, tracker: MpcTracker, model: GameModel | None = None
    ):
        if not 0 <= level < OPPONENT_LEVELS:
            raise ValueError(f"opponent level must be 0..{OPPONENT_LEVELS - 1}, got {level}")
        super().__init__(settings, tracker, model)
        self.level = level
        self.kind = f"level{level}"

    def reset(self, seed: int) -> None:
        """Start a trial with a cold tracker."""
        self._reference = None
        self.tracker.reset()

    def act(self, observation: Observation) -> Action:
        """Decide every decision period, track the level-k candidate in between."""
        decision = None
        if observation.step % self._decision_steps == 0 or self._reference is None:
            game = self.model.play(observation.other, observation.own)
            self._reference = game.opponent_trajectory(self.level)
            self._since = observation.step
            decision = OpponentDecision(observation.step, game.opponent_choice[self.level], self._reference)
        return self._follow(observation, decision)


class RandomOpponent(_Tracking):
    """At every step, a uniformly random one of its candidates, tracked for that step."""

    kind = "random"

    def __init__(self, settings: Settings, *, tracker: MpcTracker, model: GameModel | None = None):
        super().__init__(settings, tracker, model)
        self.reset(0)

    def reset(self, seed: int) -> None:
        """Seed the choice stream from the trial's seed; cold tracker."""
        self._rng = np.random.default_rng([seed, 0x52414E44])
        self._reference = None
        self.tracker.reset()

    def act(self, observation: Observation) -> Action:
        """Pick a candidate and track it for one step."""
        lib = self.library
        choice = int(self._rng.integers(lib.count))
        self._reference = lib.single(
            observation.own,
            v_max=self.settings.opponent.v_max,
            acceleration=float(lib.grid_acceleration[choice]),
            target=float(lib.grid_target[choice]),
        )
        self._since = observation.step
        return self._follow(observation, OpponentDecision(observation.step, choice, self._reference))


class HumanOpponent:
    """A person's wheel and pedals (or any source of ``HumanInput``) through the human mapping."""

    kind = "human"
    human_style = True
    """Moves by sub-steps when ``trial.human_substeps`` > 1 (a simulated opponent does not)."""

    def __init__(self, settings: Settings):
        self.settings = settings
        self.inputs = RELEASED

    def reset(self, seed: int) -> None:
        """Start a trial with the pedals released."""
        self.inputs = RELEASED

    def set_input(self, inputs: HumanInput) -> None:
        """The latest inputs; each step uses whatever was set last."""
        self.inputs = inputs

    def command(self, inputs: HumanInput, observation: Observation, dt: float | None = None) -> Action:
        """(v, w) for ``inputs`` from the robot's current speed, held for ``dt`` [s] (default: a step)."""
        s = self.settings
        v, w = map_input(
            inputs,
            current_speed=observation.own.v,
            mapping=s.human,
            limits=s.opponent,
            dt=s.trial.dt if dt is None else dt,
        )
        return Action(v, w, inputs=inputs)

    def act(self, observation: Observation, dt: float | None = None) -> Action:
        """Map the latest inputs (for a sub-step of ``dt`` [s], or a whole step)."""
        return self.command(self.inputs, observation, dt)


class ScriptedOpponent(HumanOpponent):
    """A recorded or hand-written input time series, replayed exactly through the human mapping."""

    kind = "scripted"

    def __init__(self, settings: Settings, *, script: InputScript):
        super().__init__(settings)
        self.script = script

    def act(self, observation: Observation, dt: float | None = None) -> Action:
        """The script's inputs at this step's (or sub-step's) time."""
        return self.command(self.script.at(observation.time_s), observation, dt)


class GreedyOpponent(_Tracking):
    """Full throttle, and every decision period a quintic to the lateral target farthest from the ego.

    Speed comes from the human mapping at full throttle (target v_max, at most accel_limit);
    the turn rate from the MPC tracking the quintic (ties: the target nearer its own y).
    """

    kind = "greedy"

    def __init__(self, settings: Settings, *, tracker: MpcTracker, model: GameModel | None = None):
        super().__init__(settings, tracker, model)
        self._pedals = HumanOpponent(settings)
        self._full_throttle = HumanInput(0.0, settings.human.throttle_pressed, settings.human.brake_rest)

    def reset(self, seed: int) -> None:
        """Start a trial with a cold tracker."""
        self._reference = None
        self.tracker.reset()

    def target(self, own_y: float, ego_y: float) -> float:
        """The lateral target farthest from ``ego_y`` [m], ties to the one nearer ``own_y``."""
        targets = self.settings.trajectory.lateral_targets
        return max(targets, key=lambda y: (round(abs(y - ego_y), 9), -abs(y - own_y)))

    def act(self, observation: Observation) -> Action:
        """Full-throttle speed, MPC turn rate towards the current lateral target."""
        s = self.settings
        decision = None
        if observation.step % self._decision_steps == 0 or self._reference is None:
            target = self.target(observation.own.y, observation.other.y)
            self._reference = self.library.single(
                observation.own, v_max=s.opponent.v_max, acceleration=s.human.accel_limit, target=target
            )
            self._since = observation.step
            decision = OpponentDecision(observation.step, -1, self._reference)
        tracked = self._track(observation)
        pedals = self._pedals.command(self._full_throttle, observation)
        return Action(pedals.v, tracked.u[1], mpc=tracked, decision=decision, inputs=pedals.inputs)


CHASER_LOOKAHEAD_STEPS = 5
"""Steps (1 s at 5 Hz) over which a simulated chaser checks its command against the other chasers."""
CHASER_SPEED_FRACTIONS = (1.0, 0.75, 0.5, 0.25, 0.0)
"""Shares of its own commanded speed a chaser tries, fastest first, to keep clear of the others."""
CHASER_MARGIN_M = 0.0
"""Clearance [m] a chaser keeps, over the lookahead, between the circles around its footprint and
the other chasers' (``keep_clear_speed``)."""


class KeepingClear:
    """A simulated chaser in a race of several: its own policy against the ego, exactly as in a
    two-robot race, and a collision check against the other chasers (controllers/README.md,
    Several chasers).

    The check holds the command (v, w) for ``CHASER_LOOKAHEAD_STEPS`` steps along its arc and
    every other chaser on the arc of its current speed and turn rate, and keeps the fastest share
    of v (of ``CHASER_SPEED_FRACTIONS``) for which the circles around the footprints (radius half
    the diagonal: whatever the headings, a robot may turn on the spot) stay more than
    ``CHASER_MARGIN_M`` apart at every step ahead; when none does, the share that stays clear for
    the most steps ahead, ties to the faster (a chaser ahead does not brake into the one behind
    it). The turn rate is its policy's.
    """

    def __init__(self, inner, settings: Settings):
        self.inner = inner
        self.settings = settings
        self.kind = inner.kind
        self.braked = 0
        """Steps of this trial in which the check slowed the chaser [-]."""

    @property
    def tracker(self):
        """The wrapped driver's MPC tracker (its counters are the trial's)."""
        return getattr(self.inner, "tracker", None)

    def reset(self, seed: int) -> None:
        """Start a trial: the wrapped driver's reset."""
        self.braked = 0
        self.inner.reset(seed)

    def act(self, observation: Observation) -> Action:
        """The policy's action, its speed cut when it would run into another chaser."""
        action = self.inner.act(observation)
        if not observation.others:
            return action
        v = keep_clear_speed(observation.own, action.v, action.w, observation.others, self.settings)
        if v == action.v:
            return action
        self.braked += 1
        return replace(action, v=v)


def keep_clear_speed(
    own: RobotState, v: float, w: float, others: tuple[RobotState, ...], settings: Settings
) -> float:
    """The speed [m/s] ``KeepingClear`` commands for (v [m/s], w [rad/s]) among ``others``."""
    dt, n = settings.trial.dt, CHASER_LOOKAHEAD_STEPS
    reach = footprint_reach(settings.track.robot_size)  # two circles around the footprints touch
    theirs = np.concatenate([_arc_path(other, other.v, other.w, n, dt) for other in others])
    best_v, best_steps = v, -1
    for fraction in CHASER_SPEED_FRACTIONS:
        speed = v * fraction
        path = _arc_path(own, speed, w, n, dt)
        gaps = np.hypot(*(theirs[:, 1:] - path[:, 1:]).transpose(2, 0, 1)).min(axis=0) - reach
        clear = gaps > CHASER_MARGIN_M
        if clear.all():
            return speed
        steps = int(np.argmin(clear))  # steps ahead clear before the first overlap
        if steps > best_steps:
            best_v, best_steps = speed, steps
    return best_v


def _arc_path(state: RobotState, v: float, w: float, n: int, dt: float) -> np.ndarray:
    """(1, n + 1, 2) positions [m] of a robot holding (v [m/s], w [rad/s]) for n steps of dt [s]
    from ``state`` (at least 1e-6 m/s: a stopped robot's path keeps its heading)."""
    path = np.empty((1, n + 1, 2))
    x, y, theta = state.x, state.y, state.theta
    path[0, 0] = x, y
    for j in range(1, n + 1):
        x, y, theta = arc_step(x, y, theta, max(v, 1e-6), w, dt)
        path[0, j] = x, y
    return path

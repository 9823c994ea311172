"""How a scripted rehearsal participant drives: the scene they see -> wheel and pedals.

The participant drives the opponent (red) from behind the ego (blue) and tries to pass it. What
they see is the state message: both robots' poses in the track frame (x along the track, y
across, the centres held in [y_min, y_max]). What they do is what a person at a wheel does, in
the wheel's units (steering [-1, 1], + left; throttle and brake [0, 1]; the server maps them to
(v, w) as ``controllers.human.map_input`` does: w = steering * w_max).

The intent is the greedy opponent's (``controllers.opponents.GreedyOpponent``): full throttle,
and once close behind the ego, towards the lateral target farthest from it. How well it is
carried out is the skill in [0, 1] (``DrivingStyle.of_skill``): a better driver answers a newer
scene (shorter reaction delay), holds its line until close, anticipates where the ego is going,
aims at the gap precisely, steers with a damped gain and little tremor, and brakes only when a
collision is close, and lightly; a worse one answers a scene up to 0.6 s old with a higher,
jerky steering gain (so it overshoots and weaves, and its aim, off by 0.2 m (sd), sometimes puts
it against a wall), goes for the gap from farther back, and brakes early and hard.
Every random draw comes from the participant's seed and the trial, so the same scenes give the
same inputs.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np

from controllers.config import Settings

AIM_PERIOD_S = 1.0
"""How often the participant picks the gap again (the greedy opponent's decision period) [s]."""
LOOKAHEAD_M = 1.0
"""How far ahead the participant aims at the chosen lateral position [m]."""
MAX_HEADING_RAD = 0.5
"""Steepest heading the participant aims for across the track [rad]."""
TREMOR_CORRELATION_S = 0.5
"""Correlation time of the steering tremor (an Ornstein-Uhlenbeck process) [s]."""


@dataclass(frozen=True)
class Pose:
    """A robot as the state message shows it: x, y [m], theta [rad], v [m/s]."""

    x: float
    y: float
    theta: float
    v: float

    @classmethod
    def of(cls, view: dict) -> Pose:
        """From a state message's ``ego`` or ``opponent`` object."""
        return cls(float(view["x"]), float(view["y"]), float(view["theta"]), float(view["v"]))


@dataclass(frozen=True)
class WheelInput:
    """What the participant's hands and feet do: steering [-1, 1] (+ left), throttle and brake [0, 1]."""

    steering: float
    throttle: float
    brake: float

    def message_fields(self) -> dict[str, float]:
        """The input message's steering, throttle and brake."""
        return {"steering": self.steering, "throttle": self.throttle, "brake": self.brake}


@dataclass(frozen=True)
class DrivingStyle:
    """How a participant of one skill drives.

    reaction_s: age of the scene each input answers [s]; anticipation_s: how far ahead they
    extrapolate the ego's lateral motion [s]; aim_sd_m: sd of their error in the lateral position
    they aim for [m]; steer_gain: steering per radian of heading error [1/rad]; smoothing_s: time
    constant of the hands following the intended steering [s]; tremor_sd: sd of the steering
    tremor [-]; caution_m: distance behind the ego below which, when their robots overlap
    across the track (within ``clearance_m`` [m] of touching), they brake [m]; brake: how hard [-].
    """

    reaction_s: float
    approach_m: float
    anticipation_s: float
    aim_sd_m: float
    steer_gain: float
    smoothing_s: float
    tremor_sd: float
    caution_m: float
    clearance_m: float
    brake: float

    @classmethod
    def of_skill(cls, skill: float) -> DrivingStyle:
        """The style of ``skill`` in [0, 1] (1: the best driver), each trait linear in it."""
        if not 0.0 <= skill <= 1.0:  # NaN fails too
            raise ValueError(f"skill must be in [0, 1], got {skill}")
        clumsy = 1.0 - skill
        return cls(
            reaction_s=0.2 + 0.4 * clumsy,
            approach_m=0.45 + 1.0 * clumsy,
            anticipation_s=1.0 * skill,
            aim_sd_m=0.02 + 0.2 * clumsy,
            steer_gain=1.5 + 0.7 * clumsy,
            smoothing_s=0.05 + 0.1 * skill,
            tremor_sd=0.03 + 0.1 * clumsy,
            caution_m=0.4 + 0.5 * clumsy,
            clearance_m=0.03 + 0.12 * clumsy,
            brake=0.3 + 0.7 * clumsy,
        )


class ParticipantDriver:
    """One participant's hands on the wheel: ``start_trial``, then ``respond`` to every state."""

    def __init__(self, skill: float, seed: int, settings: Settings | None = None):
        settings = settings or Settings()
        self.skill = skill
        self.style = DrivingStyle.of_skill(skill)
        self.seed = seed
        self.track = settings.track
        self.w_max = settings.opponent.w_max
        self.dt = settings.trial.dt
        self.lanes = settings.trajectory.lateral_targets
        self.start_trial(0)

    def start_trial(self, trial: int) -> None:
        """Forget the last race; the random draws of race ``trial`` (its 1-based plan number)."""
        self._rng = np.random.default_rng([self.seed, trial, 0x44524956])
        self._seen: deque[tuple[float, Pose, Pose]] = deque()
        self._last_t: float | None = None
        self._steering = 0.0
        self._tremor = 0.0
        self._target = 0.0
        self._next_aim_t = 0.0
        self._input = WheelInput(0.0, 1.0, 0.0)

    def respond(self, t: float, own: Pose, ego: Pose) -> WheelInput:
        """The input after seeing the scene of race time ``t`` [s] (own robot and the ego).

        A repeated ``t`` (a state sent again on a phase change) gets the same input."""
        if self._last_t is not None and t <= self._last_t + 1e-9:
            return self._input
        self._last_t = t
        self._seen.append((t, own, ego))
        while len(self._seen) > 1 and self._seen[1][0] <= t - self.style.reaction_s + 1e-9:
            self._seen.popleft()
        _, seen_own, seen_ego = self._seen[0]  # the newest scene at least reaction_s old
        self._input = self._act(t, seen_own, seen_ego)
        return self._input

    def _act(self, t: float, own: Pose, ego: Pose) -> WheelInput:
        style, track = self.style, self.track
        if t >= self._next_aim_t - 1e-9:  # pick the gap again, as the greedy opponent decides
            ego_y = ego.y + ego.v * math.sin(ego.theta) * style.anticipation_s
            near = ego.x - own.x < style.approach_m
            aim = (self._gap(own.y, ego_y) if near else own.y) + float(self._rng.normal(0.0, style.aim_sd_m))
            self._target = min(max(aim, track.y_min), track.y_max)
            self._next_aim_t = t + AIM_PERIOD_S
        target = self._target
        heading = math.atan2(target - own.y, LOOKAHEAD_M)
        heading = min(max(heading, -MAX_HEADING_RAD), MAX_HEADING_RAD)
        wanted = style.steer_gain * (heading - own.theta) / self.w_max
        follow = self.dt / (style.smoothing_s + self.dt)
        self._steering += follow * (wanted - self._steering)
        decay = math.exp(-self.dt / TREMOR_CORRELATION_S)
        self._tremor = decay * self._tremor + math.sqrt(1.0 - decay**2) * float(
            self._rng.normal(0.0, style.tremor_sd)
        )
        steering = min(max(self._steering + self._tremor, -1.0), 1.0)
        if self._in_the_way(own, ego):
            return WheelInput(steering, 1.0 - style.brake, style.brake)
        return WheelInput(steering, 1.0, 0.0)

    def _gap(self, own_y: float, ego_y: float) -> float:
        """The lateral position the participant aims for: the greedy opponent's lateral target
        farthest from the ego, ties to the one nearer their own y [m]."""
        return max(self.lanes, key=lambda y: (round(abs(y - ego_y), 9), -abs(y - own_y)))

    def _in_the_way(self, own: Pose, ego: Pose) -> bool:
        """Whether the ego is close ahead and overlaps across the track (a collision is near)."""
        ahead = ego.x - own.x
        across = abs(ego.y - own.y)
        return 0.0 < ahead < self.style.caution_m and across < self.track.robot_size + self.style.clearance_m

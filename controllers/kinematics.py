"""Differential-drive (unicycle) kinematics, paper eq. (1): x' = v cos th, y' = v sin th, th' = w."""

from __future__ import annotations

import math
from dataclasses import dataclass

from controllers.records import fast_init


@fast_init
@dataclass(frozen=True)
class RobotState:
    """Pose and the inputs applied over the last step.

    x, y: position of the robot's centre in the track frame [m] (x along the track).
    theta: heading from +x, counter-clockwise [rad].
    v: speed applied over the last step [m/s]; w: turn rate applied [rad/s].
    a: longitudinal acceleration of the last step, (v - v_before) / dt [m/s^2].
    """

    x: float
    y: float
    theta: float
    v: float = 0.0
    w: float = 0.0
    a: float = 0.0

    def velocity(self) -> tuple[float, float]:
        """World-frame velocity (x', y') [m/s]."""
        return self.v * math.cos(self.theta), self.v * math.sin(self.theta)

    def acceleration(self) -> tuple[float, float]:
        """World-frame acceleration (x'', y'') [m/s^2]: tangential a plus centripetal v w."""
        c, s = math.cos(self.theta), math.sin(self.theta)
        return self.a * c - self.v * self.w * s, self.a * s + self.v * self.w * c

    def as_list(self) -> list[float]:
        """[x, y, theta, v, w, a] for traces and storage."""
        return [self.x, self.y, self.theta, self.v, self.w, self.a]


def arc_step(x: float, y: float, theta: float, v: float, w: float, dt: float) -> tuple[float, float, float]:
    """Exact pose after moving with constant (v [m/s], w [rad/s]) for dt [s]."""
    if abs(w) < 1e-9:
        return x + v * dt * math.cos(theta), y + v * dt * math.sin(theta), theta + w * dt
    theta_next = theta + w * dt
    radius = v / w
    return (
        x + radius * (math.sin(theta_next) - math.sin(theta)),
        y - radius * (math.cos(theta_next) - math.cos(theta)),
        theta_next,
    )


def step(state: RobotState, v: float, w: float, dt: float) -> RobotState:
    """The robot after applying (v [m/s], w [rad/s]) for dt [s]; a is the speed change rate."""
    x, y, theta = arc_step(state.x, state.y, state.theta, v, w, dt)
    return RobotState(x, y, wrap_angle(theta), v, w, (v - state.v) / dt)


def wrap_angle(angle: float) -> float:
    """Angle folded into [-pi, pi) [rad]."""
    return (angle + math.pi) % (2.0 * math.pi) - math.pi

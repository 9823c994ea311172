"""Human-style inputs (steering wheel, pedals) and their mapping to (v, w) (controllers/README.md, Opponents).

Steering is in [-1, 1], +1 turning fully left (counter-clockwise, towards +y); throttle and
brake are pedal readings that the calibration maps to [0, 1].
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from controllers.config import HumanMapping, RobotLimits


@dataclass(frozen=True)
class HumanInput:
    """Raw inputs: steering [-1, 1] (+ left), throttle and brake pedal readings [-]."""

    steering: float = 0.0
    throttle: float = 0.0
    brake: float = 0.0


RELEASED = HumanInput()
"""Pedals released and the wheel centred: what a lost input counts as."""


def pedal_fraction(raw: float, *, rest: float, pressed: float) -> float:
    """How far a pedal is pressed, 0 at ``rest`` to 1 at ``pressed``, clipped to [0, 1]."""
    return min(max((raw - rest) / (pressed - rest), 0.0), 1.0)


def shaped_steering(raw: float, mapping: HumanMapping) -> float:
    """Steering after inversion and dead zone, rescaled so it still reaches +-1 [-]."""
    s = -raw if mapping.invert_steering else raw
    s = min(max(s, -1.0), 1.0)
    if abs(s) <= mapping.dead_zone:
        return 0.0
    return math.copysign((abs(s) - mapping.dead_zone) / (1.0 - mapping.dead_zone), s)


def target_speed(inputs: HumanInput, *, mapping: HumanMapping, limits: RobotLimits) -> float:
    """Speed the pedals ask for [m/s]: throttle * v_max, lowered by the brake fraction."""
    throttle = pedal_fraction(inputs.throttle, rest=mapping.throttle_rest, pressed=mapping.throttle_pressed)
    brake = pedal_fraction(inputs.brake, rest=mapping.brake_rest, pressed=mapping.brake_pressed)
    return max(throttle - brake, 0.0) * limits.v_max


def ramp_speed(current: float, target: float, *, accel_limit: float, dt: float) -> float:
    """Speed after moving from ``current`` towards ``target`` [m/s] at most accel_limit [m/s^2] for dt [s]."""
    step = accel_limit * dt
    return current + min(max(target - current, -step), step)


def map_input(
    inputs: HumanInput, *, current_speed: float, mapping: HumanMapping, limits: RobotLimits, dt: float
) -> tuple[float, float]:
    """(v [m/s], w [rad/s]) for one step of ``dt`` [s] from raw inputs."""
    target = target_speed(inputs, mapping=mapping, limits=limits)
    v = ramp_speed(current_speed, target, accel_limit=mapping.accel_limit, dt=dt)
    v = min(max(v, 0.0), limits.v_max)
    return v, shaped_steering(inputs.steering, mapping) * limits.w_max


@dataclass(frozen=True)
class InputScript:
    """A time series of inputs, held from each sample until the next (zero-order hold).

    t: (n,) increasing sample times from the trial's start [s]; steering, throttle, brake: (n,).
    """

    t: np.ndarray
    steering: np.ndarray
    throttle: np.ndarray
    brake: np.ndarray

    def __post_init__(self) -> None:
        n = len(self.t)
        if n == 0:
            raise ValueError("script has no samples")
        for name in ("t", "steering", "throttle", "brake"):
            values = np.asarray(getattr(self, name), dtype=float)
            if values.shape != (n,):
                raise ValueError(f"script column {name} has {values.size} values, expected {n}")
            if not np.all(np.isfinite(values)):
                raise ValueError(f"script column {name} holds a NaN or infinite value")
            object.__setattr__(self, name, values)
        if np.any(np.diff(self.t) < 0):
            raise ValueError("script times must not decrease")
        if np.any(np.abs(self.steering) > 1):
            raise ValueError("script steering must lie in [-1, 1]")

    def at(self, time_s: float) -> HumanInput:
        """Inputs in force at ``time_s`` [s]; before the first sample, the released inputs."""
        i = int(np.searchsorted(self.t, time_s + 1e-9, side="right")) - 1
        if i < 0:
            return RELEASED
        return HumanInput(float(self.steering[i]), float(self.throttle[i]), float(self.brake[i]))

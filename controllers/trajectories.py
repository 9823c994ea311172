"""Quintic trajectory candidates (paper Sec. II-B, eq. 2-5), built for all candidates at once.

A quintic on [0, t_T] is fixed by six boundary values (position, velocity, acceleration at
both ends). That map is linear and the same at every decision, so it is inverted once here and
a decision only multiplies a (6, K) matrix of boundary values by a precomputed (3 N_t, 6) matrix.
Candidate c of a grid with accelerations a_i and lateral targets y_j is c = i * len(y) + j.
"""

from __future__ import annotations

import numpy as np

from controllers.config import TrajectoryConfig
from controllers.kinematics import RobotState


class Trajectory:
    """One sampled trajectory: ``samples[d, j, axis]`` is the d-th time derivative (position [m],
    velocity [m/s], acceleration [m/s^2]) of x (axis 0) or y (axis 1) at offset j * dt from the
    decision, j = 0 .. N_t - 1."""

    __slots__ = ("samples", "_reference")

    def __init__(self, samples: np.ndarray):
        self.samples = samples
        self._reference: tuple[np.ndarray, np.ndarray] | None = None

    @property
    def x(self) -> np.ndarray:
        """(3, N_t) x position [m], velocity [m/s], acceleration [m/s^2]."""
        return self.samples[:, :, 0]

    @property
    def y(self) -> np.ndarray:
        """(3, N_t) y position [m], velocity [m/s], acceleration [m/s^2]."""
        return self.samples[:, :, 1]

    def points(self) -> np.ndarray:
        """(N_t, 2) positions [m]."""
        return self.samples[0]

    def blend(self, other: Trajectory, weight: float) -> Trajectory:
        """(1 - weight) * self + weight * other, point by point (derivatives blend alike)."""
        if weight == 0.0:
            return self
        return Trajectory((1.0 - weight) * self.samples + weight * other.samples)

    def reference(self) -> tuple[np.ndarray, np.ndarray]:
        """Tracking references at every sample, computed once: states (N_t, 3) and inputs (N_t, 2).

        States (x [m], y [m], th_ref = atan2(y', x') [rad]); inputs (v_ref = |(x', y')| [m/s],
        w_ref = th_ref' = (x' y'' - y' x'') / v^2 [rad/s], 0 where the speed is ~0).
        """
        if self._reference is None:
            samples = self.samples
            vx, vy = samples[1, :, 0], samples[1, :, 1]
            ax, ay = samples[2, :, 0], samples[2, :, 1]
            speed_sq = vx * vx + vy * vy
            states = np.empty((samples.shape[1], 3))
            states[:, :2] = samples[0]
            states[:, 2] = np.arctan2(vy, vx)
            inputs = np.empty((samples.shape[1], 2))
            inputs[:, 0] = np.sqrt(speed_sq)
            inputs[:, 1] = np.where(speed_sq > 1e-12, (vx * ay - vy * ax) / np.maximum(speed_sq, 1e-12), 0.0)
            self._reference = (states, inputs)
        return self._reference


class CandidateLibrary:
    """The fixed linear map from boundary values to sampled quintics, and the candidate grid."""

    def __init__(self, config: TrajectoryConfig, dt: float):
        """config: horizon and grid; dt: sample time [s]."""
        self.horizon_s = config.horizon_s
        self.points = max(1, round(config.horizon_s / dt))
        self.dt = dt
        accelerations = np.asarray(config.accelerations, dtype=float)
        targets = np.asarray(config.lateral_targets, dtype=float)
        self.accelerations = accelerations
        """Distinct a_set of the grid [m/s^2]."""
        self.targets = targets
        """Distinct y_T of the grid [m]."""
        self.grid_acceleration_index = [i for i in range(len(accelerations)) for _ in targets]
        """Index into ``accelerations`` of each candidate."""
        self.grid_target_index = [j for _ in accelerations for j in range(len(targets))]
        """Index into ``targets`` of each candidate."""
        self.grid_acceleration = accelerations[self.grid_acceleration_index]
        """a_set of each candidate [m/s^2]."""
        self.grid_target = targets[self.grid_target_index]
        """y_T of each candidate [m]."""
        self.count = len(self.grid_target)
        # Pairs (i_opp, i_ego) of candidates plus a stationary one (index count) -> flat index into
        # the (A+1, A+1) longitudinal and (Y+1, Y+1) lateral reward blocks.
        a_of = np.array(self.grid_acceleration_index + [len(accelerations)])
        y_of = np.array(self.grid_target_index + [len(targets)])
        self.pair_long_index = a_of[:, None] * (len(accelerations) + 1) + a_of[None, :]
        self.pair_lat_index = y_of[:, None] * (len(targets) + 1) + y_of[None, :]
        self.sample_map = _sample_map(self.horizon_s, self.points, dt)
        """(3 N_t, 6): boundary values (p0, v0, a0, pT, vT, aT) -> sampled p, v, a."""
        self.position_map = self.sample_map[: self.points]
        """(N_t, 6): boundary values -> sampled positions."""

    def sample(self, boundary: np.ndarray) -> np.ndarray:
        """(6, K) boundary values -> (3, N_t, K) sampled position, velocity, acceleration."""
        return (self.sample_map @ boundary).reshape(3, self.points, boundary.shape[1])

    def single(self, state: RobotState, *, v_max: float, acceleration: float, target: float) -> Trajectory:
        """One quintic for (a_set [m/s^2], y_T [m]), e.g. the greedy opponent's."""
        vx, vy = state.velocity()
        ax, ay = state.acceleration()
        (distance,), (v_end,) = longitudinal_target(vx, [float(acceleration)], self.horizon_s, v_max)
        x = state.x
        # The (6, 2) boundary values of ``boundary`` for one candidate: x column, then y column.
        boundary = np.array(
            [[x, state.y], [vx, vy], [ax, ay], [x + distance, float(target)], [v_end, 0.0], [0.0, 0.0]]
        )
        return Trajectory(self.sample(boundary))


def longitudinal_target(
    v0: float, accelerations: list[float], horizon_s: float, v_max: float
) -> tuple[list[float], list[float]]:
    """Distances [m] and end speeds [m/s] of the speed profile clip(v0 + a_set t, 0, v_max) over
    [0, horizon_s] [s], for each a_set [m/s^2] (accelerate, then cruise at the cap, or stop)."""
    distances, ends = [], []
    for a in accelerations:
        # Segments between 0, the times the speed reaches 0 and v_max (if inside), and horizon_s;
        # the speed is linear on each, so its mean is the speed at the segment's middle.
        half = a * 0.5
        t0 = 0.0
        distance = 0.0
        if a != 0.0:
            t_stop, t_cap = (0.0 - v0) / a, (v_max - v0) / a
            if t_cap < t_stop:
                t_stop, t_cap = t_cap, t_stop
            for t1 in (t_stop, t_cap):
                if 0.0 < t1 < horizon_s:
                    v_mid = v0 + half * (t0 + t1)
                    if v_mid >= v_max:
                        distance += v_max * (t1 - t0)
                    elif v_mid > 0.0:
                        distance += v_mid * (t1 - t0)  # exact: the speed is linear on the segment
                    t0 = t1
        v_mid = v0 + half * (t0 + horizon_s)
        if v_mid >= v_max:
            distance += v_max * (horizon_s - t0)
        elif v_mid > 0.0:
            distance += v_mid * (horizon_s - t0)
        distances.append(distance)
        ends.append(min(max(v0 + a * horizon_s, 0.0), v_max))
    return distances, ends


def quintic_conditions(T: float) -> np.ndarray:
    """(6, 6) map from quintic coefficients a_0..a_5 to (p, v, a) at t = 0 and at t = T [s]."""
    return np.array(
        [
            [1, 0, 0, 0, 0, 0],
            [0, 1, 0, 0, 0, 0],
            [0, 0, 2, 0, 0, 0],
            [1, T, T**2, T**3, T**4, T**5],
            [0, 1, 2 * T, 3 * T**2, 4 * T**3, 5 * T**4],
            [0, 0, 2, 6 * T, 12 * T**2, 20 * T**3],
        ],
        dtype=float,
    )


def _sample_map(horizon_s: float, points: int, dt: float) -> np.ndarray:
    T = horizon_s
    powers = np.arange(6)
    conditions = quintic_conditions(T)
    coefficients = np.linalg.inv(conditions)  # boundary values -> a0..a5
    t = np.arange(points)[:, None] * dt
    position = t**powers
    velocity = powers * np.where(powers >= 1, t ** np.maximum(powers - 1, 0), 0.0)
    acceleration = powers * (powers - 1) * np.where(powers >= 2, t ** np.maximum(powers - 2, 0), 0.0)
    return np.vstack((position, velocity, acceleration)) @ coefficients


def tracking_reference(trajectory: Trajectory, *, offset: int, horizon: int) -> tuple[np.ndarray, np.ndarray]:
    """MPC references for the ``horizon`` steps after sample ``offset`` of ``trajectory``.

    Returns x_ref (horizon, 3) = (x [m], y [m], th_ref [rad]) for X(k+1)..X(k+horizon) and
    u_ref (horizon, 2) = (v_ref [m/s], w_ref [rad/s]) for u(k)..u(k+horizon-1) (see
    ``Trajectory.reference``). Samples past the trajectory's end repeat its last one.
    """
    states, inputs = trajectory.reference()
    last = len(states) - 1
    if offset + horizon <= last:
        return states[offset + 1 : offset + 1 + horizon], inputs[offset : offset + horizon]
    state_index = np.minimum(offset + 1 + np.arange(horizon), last)
    input_index = np.minimum(offset + np.arange(horizon), last)
    return states[state_index], inputs[input_index]

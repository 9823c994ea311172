"""A robot's whole candidate grid from a ``CandidateLibrary`` (test-only: the product samples
candidates through ``controllers.levelk.Game`` or one at a time with ``CandidateLibrary.single``)."""

from __future__ import annotations

import numpy as np

from controllers.kinematics import RobotState
from controllers.trajectories import CandidateLibrary, longitudinal_target


def boundary(
    lib: CandidateLibrary, state: RobotState, *, v_max: float, accelerations, targets
) -> tuple[np.ndarray, np.ndarray]:
    """Boundary values (6, K) in x and in y for candidates (a_set [m/s^2], y_T [m]) from ``state``."""
    vx, vy = state.velocity()
    ax, ay = state.acceleration()
    distance, v_end = longitudinal_target(vx, np.asarray(accelerations).tolist(), lib.horizon_s, v_max)
    k = len(targets)
    bx = np.empty((6, k))
    bx[0], bx[1], bx[2] = state.x, vx, ax
    bx[3], bx[4], bx[5] = state.x + np.array(distance), v_end, 0.0
    by = np.empty((6, k))
    by[0], by[1], by[2] = state.y, vy, ay
    by[3], by[4], by[5] = targets, 0.0, 0.0
    return bx, by


def grid_candidates(
    lib: CandidateLibrary, state: RobotState, *, v_max: float
) -> tuple[np.ndarray, np.ndarray]:
    """The grid's candidates of a robot: sampled x and y, each (3, N_t, C)."""
    bx, by = boundary(lib, state, v_max=v_max, accelerations=lib.grid_acceleration, targets=lib.grid_target)
    samples = lib.sample(np.concatenate((bx, by), axis=1))
    return samples[:, :, : lib.count], samples[:, :, lib.count :]

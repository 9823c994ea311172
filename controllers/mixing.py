"""Adaptive trajectory mixing (paper Sec. IV-B, Alg. 1)."""

from __future__ import annotations

from controllers.config import MixingConfig
from controllers.trajectories import Trajectory


def update_potential(potential: float, *, level_changed: bool, config: MixingConfig) -> float:
    """Level-change potential P_c [-] after one decision (eq. 11).

    A change of the estimated level drops P_c by pc_lim (to 0); keeping it adds pc_step;
    the result is clipped to [0, pc_lim].
    """
    delta = -config.pc_lim if level_changed else config.pc_step
    return min(max(potential + delta, 0.0), config.pc_lim)


def mix(best: Trajectory, fail_safe: Trajectory, potential: float) -> Trajectory:
    """(1 - P_c) * best + P_c * fail_safe, point by point (Alg. 1, line 10)."""
    return best.blend(fail_safe, potential)

"""Footprints, collisions and track walls of the race world."""

from __future__ import annotations

import math

import numpy as np

from controllers.config import TrackConfig
from controllers.kinematics import RobotState
from controllers.safety import footprint_reach


def footprint(state: RobotState, size: float) -> np.ndarray:
    """(4, 2) corners [m] of a robot's square footprint of side ``size`` [m], turned by its heading."""
    c, s = math.cos(state.theta), math.sin(state.theta)
    half = size / 2.0
    local = np.array([[half, half], [-half, half], [-half, -half], [half, -half]])
    return local @ np.array([[c, s], [-s, c]]) + np.array([state.x, state.y])


def footprints_overlap(a: RobotState, b: RobotState, size: float) -> bool:
    """Whether two square footprints of side ``size`` [m] overlap (separating-axis test)."""
    if math.hypot(a.x - b.x, a.y - b.y) > footprint_reach(size):  # too far apart to touch
        return False
    corners_a, corners_b = footprint(a, size), footprint(b, size)
    for theta in (a.theta, b.theta):
        for axis in ((math.cos(theta), math.sin(theta)), (-math.sin(theta), math.cos(theta))):
            pa, pb = corners_a @ axis, corners_b @ axis
            if pa.max() <= pb.min() or pb.max() <= pa.min():
                return False
    return True


def first_overlap(states: tuple[RobotState, ...], size: float) -> tuple[int, int] | None:
    """The first pair (i, j), i < j, of robots whose footprints overlap, or None; robot 0 is the ego,
    so its pairs (0, 1), (0, 2), ... come before the chasers' own pairs (1, 2), ...."""
    for i in range(len(states)):
        for j in range(i + 1, len(states)):
            if footprints_overlap(states[i], states[j], size):
                return i, j
    return None


def keep_on_track(state: RobotState, track: TrackConfig) -> tuple[RobotState, bool]:
    """The state with its centre held inside the track's lateral range (a wall), and whether it hit it."""
    y = min(max(state.y, track.y_min), track.y_max)
    if y == state.y:
        return state, False
    return RobotState(state.x, y, state.theta, state.v, state.w, state.a), True


CONTACT_TOLERANCE_M = 1e-9
"""A footprint this close to a wall line [m] touches it (a robot held at the bound, heading along
the track, lies exactly on the line)."""


def wall_contact(state: RobotState, track: TrackConfig) -> int:
    """Which wall a robot's turned footprint touches: +1 the left one (the y_max side, +y), -1 the
    right one (y_min), 0 none.

    The walls are the lines half a robot outside the centre's range (as drawn): y_max + size / 2
    and y_min - size / 2. The footprint reaches (size / 2)(|cos theta| + |sin theta|) [m] across
    the track from its centre, so a robot held at the bound touches at any heading, and a turned
    one touches before its centre gets there.
    """
    half = track.robot_size / 2.0
    reach = half * (abs(math.cos(state.theta)) + abs(math.sin(state.theta)))
    if state.y + reach >= track.y_max + half - CONTACT_TOLERANCE_M:
        return 1
    if state.y - reach <= track.y_min - half + CONTACT_TOLERANCE_M:
        return -1
    return 0

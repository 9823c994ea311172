"""Plain-numpy geometry of what the race view draws (no viser import: testable on its own)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from controllers.config import TrackConfig

EGO_COLOR = (30, 90, 230)
"""Ego robot: blue (paper)."""
OPPONENT_COLOR = (220, 40, 40)
"""Opponent robot: red (paper)."""
TRAJECTORY_COLORS = {"best": (220, 30, 30), "fail_safe": (20, 20, 20), "mixed": (30, 90, 230)}
"""The paper's colours: best red, fail-safe black, mixed blue."""
ROBOT_HEIGHT_M = 0.1
"""Height of the drawn robot boxes, live and in replays [m]."""
LEVEL_COLORS = [(120, 200, 120), (230, 170, 40), (170, 90, 200)]
"""Predicted level-0/1/2 opponent trajectories."""


def polyline_segments(points: list[list[float]] | np.ndarray, z: float = 0.01) -> np.ndarray:
    """(N-1, 2, 3) line segments joining (N, 2) points [m] at height z [m]; empty (0, 2, 3) if N < 2."""
    p = np.asarray(points, dtype=float).reshape(-1, 2)
    if len(p) < 2:
        return np.zeros((0, 2, 3))
    xyz = np.column_stack((p, np.full(len(p), z)))
    return np.stack((xyz[:-1], xyz[1:]), axis=1)


def segment_colors(segments: np.ndarray, color: tuple[int, int, int]) -> np.ndarray:
    """(N, 2, 3) uint8 colours for ``segments`` (viser wants arrays)."""
    return np.tile(np.asarray(color, dtype=np.uint8), (len(segments), 2, 1))


def track_lines(track: TrackConfig, x_from: float, x_to: float) -> np.ndarray:
    """(3, 2, 3) segments: the two lateral bounds and the centre line between x_from and x_to [m]."""
    centre = 0.5 * (track.y_min + track.y_max)
    ys = (track.y_min - track.robot_size / 2, track.y_max + track.robot_size / 2, centre)
    return np.array([[[x_from, y, 0.0], [x_to, y, 0.0]] for y in ys])


def heading_quaternion(theta: float) -> tuple[float, float, float, float]:
    """wxyz: rotation about +z by theta [rad], local frame to track frame."""
    return (math.cos(theta / 2), 0.0, 0.0, math.sin(theta / 2))


@dataclass(frozen=True)
class Pose:
    """A robot as drawn: x, y [m], theta [rad] in the track frame."""

    x: float
    y: float
    theta: float


@dataclass(frozen=True)
class RaceSnapshot:
    """What one tick of a participant's race looks like, in plain numbers.

    best / fail_safe / mixed: (N, 2) reference points of the ego [m] (N = 0 before the first
    decision); predicted: (3, M, 2) points of the predicted level-0/1/2 opponent [m] (M = 0 when
    unknown); belief: P(opponent level 0, 1, 2) [-].
    """

    phase: str
    ego: Pose
    opponent: Pose
    best: np.ndarray
    fail_safe: np.ndarray
    mixed: np.ndarray
    predicted: np.ndarray
    belief: np.ndarray

    @property
    def shows_plans(self) -> bool:
        """Whether the trajectories belong to the race on screen (not to the last one)."""
        return self.phase in ("running", "finished")


@dataclass(frozen=True)
class CameraPose:
    """A camera: position and look-at point [m], up direction [-], all in the track frame."""

    position: tuple[float, float, float]
    look_at: tuple[float, float, float]
    up: tuple[float, float, float] = (0.0, 0.0, 1.0)


CHASE_BACK_M = 2.0
"""Chase camera: distance behind the followed robot [m]."""
CHASE_HEIGHT_M = 1.0
"""Chase camera: height above the track [m]."""
CHASE_AHEAD_M = 3.0
"""Chase camera: how far ahead of the robot it looks [m]."""
TOP_HEIGHT_M = 7.0
"""Top view: height above the track [m]."""
TOP_AHEAD_M = 2.0
"""Top view: how far ahead of the followed robot its centre lies [m]."""


def chase_camera(pose: Pose) -> CameraPose:
    """A camera behind and above ``pose``, looking along its heading."""
    c, s = math.cos(pose.theta), math.sin(pose.theta)
    return CameraPose(
        position=(pose.x - CHASE_BACK_M * c, pose.y - CHASE_BACK_M * s, CHASE_HEIGHT_M),
        look_at=(pose.x + CHASE_AHEAD_M * c, pose.y + CHASE_AHEAD_M * s, 0.0),
    )


def top_camera(pose: Pose, track: TrackConfig) -> CameraPose:
    """A camera high above the track centre line near ``pose``, looking (almost) straight down.

    It leans 0.5 m towards -y so that +y is up on screen and the track runs left to right.
    """
    centre = 0.5 * (track.y_min + track.y_max)
    x = pose.x + TOP_AHEAD_M
    return CameraPose(position=(x, centre - 0.5, TOP_HEIGHT_M), look_at=(x, centre, 0.0))


BAR_WIDTH_M = 0.25
"""Belief bars: width (and depth) of each bar [m]."""
BAR_MAX_HEIGHT_M = 1.0
"""Belief bars: height of a bar at probability 1 [m]."""
BAR_MIN_HEIGHT_M = 0.01
"""Belief bars: height of a bar at probability 0, so it stays visible [m]."""


def belief_bars(
    belief: np.ndarray, *, ego: Pose, track: TrackConfig
) -> list[tuple[tuple[float, float, float], tuple[float, float, float]]]:
    """(centre [m], dimensions [m]) of three bars, P(level 0, 1, 2), beside the track next to the ego."""
    y = track.y_max + track.robot_size + BAR_WIDTH_M
    bars = []
    for i, p in enumerate(np.clip(np.asarray(belief, dtype=float).reshape(3), 0.0, 1.0)):
        height = BAR_MIN_HEIGHT_M + float(p) * BAR_MAX_HEIGHT_M
        x = ego.x + (i - 1) * 1.5 * BAR_WIDTH_M
        bars.append(((x, y, height / 2), (BAR_WIDTH_M, BAR_WIDTH_M, height)))
    return bars

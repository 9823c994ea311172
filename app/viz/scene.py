"""Plain-numpy geometry of what the race view draws (no viser import: testable on its own)."""

from __future__ import annotations

import math

import numpy as np

from controllers.config import TrackConfig

EGO_COLOR = (30, 90, 230)
"""Ego robot: blue (paper)."""
OPPONENT_COLOR = (220, 40, 40)
"""Opponent robot: red (paper)."""
TRAJECTORY_COLORS = {"best": (220, 30, 30), "fail_safe": (20, 20, 20), "mixed": (30, 90, 230)}
"""The paper's colours: best red, fail-safe black, mixed blue."""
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

"""Plain-numpy geometry of what the race view draws (no viser import: testable on its own)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from controllers.config import TrackConfig

EGO_COLOR = (30, 90, 230)
"""Ego robot: blue (paper)."""
OPPONENT_COLOR = (220, 40, 40)
"""Opponent robot: red (paper); in a race against several chasers, the participant's own."""
OTHER_CHASER_COLORS = ((235, 140, 0), (40, 160, 70))
"""The other chasers of a race against several, in start order: orange, green."""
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


def track_surface(
    track: TrackConfig, x_from: float, x_to: float
) -> tuple[tuple[float, float, float], tuple[float, float, float]]:
    """(centre [m], dimensions [m]) of the drivable surface: the lateral range plus half a robot each side."""
    y_low, y_high = track.y_min - track.robot_size / 2, track.y_max + track.robot_size / 2
    return (
        (0.5 * (x_from + x_to), 0.5 * (y_low + y_high), -0.01),
        (x_to - x_from, y_high - y_low, 0.02),
    )


WALL_HEIGHT_M = 0.12
"""Height of the drawn track walls [m]."""
WALL_WIDTH_M = 0.05
"""Width of the drawn track walls [m]."""


def track_walls(
    track: TrackConfig, x_from: float, x_to: float
) -> list[tuple[tuple[float, float, float], tuple[float, float, float]]]:
    """(centre [m], dimensions [m]) of the two walls, just outside the drivable surface."""
    y_low, y_high = track.y_min - track.robot_size / 2, track.y_max + track.robot_size / 2
    x, length = 0.5 * (x_from + x_to), x_to - x_from
    return [
        ((x, y - side * WALL_WIDTH_M / 2, WALL_HEIGHT_M / 2), (length, WALL_WIDTH_M, WALL_HEIGHT_M))
        for y, side in ((y_low, 1.0), (y_high, -1.0))
    ]


def distance_marks(track: TrackConfig, x_from: float, x_to: float, every_m: float = 1.0) -> np.ndarray:
    """(N, 2, 3) segments across the track surface every ``every_m`` [m] from x_from to x_to."""
    y_low, y_high = track.y_min - track.robot_size / 2, track.y_max + track.robot_size / 2
    xs = np.arange(math.ceil(x_from / every_m) * every_m, x_to + 1e-9, every_m)
    return np.array([[[x, y_low, 0.001], [x, y_high, 0.001]] for x in xs])


@dataclass(frozen=True)
class Pose:
    """A robot as drawn: x, y [m], theta [rad] in the track frame."""

    x: float
    y: float
    theta: float


@dataclass(frozen=True)
class RivalSnapshot:
    """The ego's model of one chaser of a race against several at its last decision: belief
    P(level 0, 1, 2) [-], P_c [-], and its reference against that chaser alone (the best response
    of level k* + 1 of the game against it), (N, 2) points [m]."""

    belief: tuple[float, ...]
    potential: float
    reference: np.ndarray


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
    potential: float = 0.0
    """The level-change potential P_c of the last decision [-]."""
    layers: frozenset[str] = frozenset()
    """What the participant may see besides the robots: any of 'plans', 'predictions', 'belief'."""
    chasers: tuple[Pose, ...] = ()
    """A race against several chasers: every chaser in start order (``opponent`` among them)."""
    own_chaser: int = 0
    """Which of ``chasers`` is the participant's robot (0-based)."""
    rivals: tuple[RivalSnapshot, ...] = ()
    """The ego's model of each chaser (start order) at its last decision; empty in a two-robot race."""
    threat: int = 0
    """The most threatening chaser at the last decision (0-based start order)."""

    @property
    def others(self) -> tuple[int, ...]:
        """Indices of the chasers besides the participant's robot, in start order."""
        return tuple(i for i in range(len(self.chasers)) if i != self.own_chaser)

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


CHASE_HEADING_LAG_S = 0.25
"""Chase camera: time constant with which its heading follows the robot's [s]."""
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


def chase_camera(pose: Pose, heading: float | None = None) -> CameraPose:
    """A camera behind and above ``pose``, looking along ``heading`` [rad] (default: the robot's)."""
    heading = pose.theta if heading is None else heading
    c, s = math.cos(heading), math.sin(heading)
    return CameraPose(
        position=(pose.x - CHASE_BACK_M * c, pose.y - CHASE_BACK_M * s, CHASE_HEIGHT_M),
        look_at=(pose.x + CHASE_AHEAD_M * c, pose.y + CHASE_AHEAD_M * s, 0.0),
    )


CHASE_FOV_RAD = math.radians(60.0)
"""Chase camera: vertical field of view set on the participant's client [rad]."""
CHASE_MAX_YAW_RAD = math.radians(30.0)
"""Chase camera: farthest its heading turns from the track's direction (+x) [rad], so a robot
that faces a wall is seen from behind with the track ahead, not only the wall."""
CHASE_MARGIN_RAD = math.radians(3.0)
"""Chase camera: how far inside the view's edges the robots are kept [rad]."""
CHASE_MAX_DISTANCE_M = 20.0
"""Chase camera: farthest it pulls back from the point it looks at [m]."""


def race_camera(
    own: Pose,
    other: Pose,
    heading: float,
    track: TrackConfig,
    *,
    fov: float = CHASE_FOV_RAD,
    aspect: float = 1.0,
) -> CameraPose:
    """The participant's chase camera: behind ``own`` (their robot), keeping ``other`` in view too.

    It looks along ``heading`` [rad] held within ``CHASE_MAX_YAW_RAD`` of +x, at the point
    ``CHASE_AHEAD_M`` ahead of ``own`` (its y kept between the walls), from ``CHASE_BACK_M`` behind
    and ``CHASE_HEIGHT_M`` up at heading 0; it pulls back along its line of sight as far as both
    robots need to lie inside the view (``fov`` [rad] vertical, ``aspect`` width / height [-]),
    ``CHASE_MARGIN_RAD`` inside its edges. A robot counts as the sphere round its box: a sphere
    of radius r whose centre is rho off the axis and h along it lies inside a cone of half-angle
    a when rho + r / cos(a) <= h tan(a), which gives the distance needed in closed form.
    """
    yaw = min(max(_wrap(heading), -CHASE_MAX_YAW_RAD), CHASE_MAX_YAW_RAD)
    c, s = math.cos(yaw), math.sin(yaw)
    half_robot = track.robot_size / 2
    low, high = track.y_min - half_robot, track.y_max + half_robot
    focus = (own.x + CHASE_AHEAD_M * c, min(max(own.y + CHASE_AHEAD_M * s, low), high), 0.0)
    run = CHASE_BACK_M + CHASE_AHEAD_M
    base = math.hypot(run, CHASE_HEIGHT_M)
    cos_p, sin_p = run / base, CHASE_HEIGHT_M / base
    axis = (cos_p * c, cos_p * s, -sin_p)  # the line of sight, pitched down
    half = min(fov / 2, math.atan(math.tan(fov / 2) * aspect)) - CHASE_MARGIN_RAD
    tan_h, cos_h = math.tan(half), math.cos(half)
    radius = math.sqrt(2 * half_robot**2 + (ROBOT_HEIGHT_M / 2) ** 2)
    distance = base
    for robot in (own, other):
        q = (robot.x - focus[0], robot.y - focus[1], ROBOT_HEIGHT_M / 2)
        along = q[0] * axis[0] + q[1] * axis[1] + q[2] * axis[2]
        off = math.sqrt(max(q[0] ** 2 + q[1] ** 2 + q[2] ** 2 - along**2, 0.0))
        distance = max(distance, (off + radius / cos_h) / tan_h - along)
    distance = min(distance, CHASE_MAX_DISTANCE_M)
    position = tuple(f - distance * a for f, a in zip(focus, axis, strict=True))
    return CameraPose(position=position, look_at=focus)  # type: ignore[arg-type]


def _wrap(angle: float) -> float:
    return (angle + math.pi) % (2 * math.pi) - math.pi


def follow_heading(current: float, target: float, elapsed_s: float) -> float:
    """The chase camera's heading [rad] after ``elapsed_s`` [s] of first-order lag towards ``target``."""
    if elapsed_s <= 0:
        return current
    error = (target - current + math.pi) % (2 * math.pi) - math.pi
    return current + error * (1.0 - math.exp(-elapsed_s / CHASE_HEADING_LAG_S))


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

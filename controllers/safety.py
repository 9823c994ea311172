"""Collision avoidance of the 'safe' controller: a clearance filter on the candidates and a kept escape.

Every ego candidate is checked against the opponent's predictions: the estimated level's and a
constant-velocity extrapolation of the opponent's current motion (which covers the random, greedy
and human opponents that no level predicts) over the safety horizon, the two other levels' over
the first ``other_levels_s`` of it.
The clearance of two turned square footprints at one instant is their separating-axis gap (the
largest gap between their projections on the track's and the footprints' own axes: positive
exactly when they do not overlap). A candidate is safe when its smallest clearance over the
horizon and the predictions is at least the margin; the ego's best and fail-safe responses are
taken among the safe candidates only, with the game's own tie rule.

No candidate keeps clear of an opponent that is faster and right behind: blocking it ends in a
rear-end collision sooner or later. So at every step the ego keeps an escape: the fastest
longitudinal profile and a quintic to a track edge in ``escape_s``. It keeps tracking the mixed
reference as long as, from the state that reference reaches at the next step, an escape to one of
the two edges still keeps clear (by the margin plus what the opponent closes at the top-speed
difference in ``yield_s``) of the opponent's estimated-level prediction and its constant-velocity
path over ``backup_s``; otherwise it gives way now, to the edge on its side of where the opponent's
speed and turn rate take it, and resumes blocking when the opponent has fallen back by ``release_gap`` (see
controllers/README.md for why this design).
"""

from __future__ import annotations

import functools
import math

import numpy as np

from controllers.config import SafetyConfig, TrackConfig
from controllers.kinematics import RobotState
from controllers.trajectories import CandidateLibrary, Trajectory, quintic_conditions


def constant_velocity_path(state: RobotState, points: int, dt: float) -> np.ndarray:
    """(points, 2) positions [m] of a robot that keeps its speed [m/s] and heading, every ``dt`` [s]."""
    t = np.arange(points) * dt
    vx, vy = state.velocity()
    return np.stack((state.x + vx * t, state.y + vy * t), axis=1)


def half_extent(theta: np.ndarray | float, size: float) -> np.ndarray | float:
    """Half-side [m] of the axis-aligned box around a square footprint of side ``size`` [m] turned
    by ``theta`` [rad]: (size / 2)(|cos| + |sin|), the same along x and y."""
    return 0.5 * size * (np.abs(np.cos(theta)) + np.abs(np.sin(theta)))


def path_headings(paths: np.ndarray) -> np.ndarray:
    """(..., n) headings [rad] along (..., n, 2) paths, from each point to the next (the last repeats)."""
    steps = np.diff(paths, axis=-2)
    steps = np.concatenate((steps, steps[..., -1:, :]), axis=-2) if steps.shape[-2] else np.zeros_like(paths)
    return np.arctan2(steps[..., 1], steps[..., 0])


def clearances(ego: np.ndarray, opponent: np.ndarray, size: float) -> np.ndarray:
    """Smallest clearance [m] of each ego path against every opponent path.

    ego: (K, n, 2) candidate positions [m]; opponent: (P, n, 2) predicted positions [m] at the same
    instants; size: footprint side [m]. The clearance at one instant is the separating-axis gap of
    the two turned square footprints (headings along each path): the largest gap between their
    projections on the track's axes and on each footprint's own axes, positive exactly when they
    do not overlap (the test ``app.race.world.footprints_overlap`` judges collisions by). Returns
    (K,) minima over instants and predictions.
    """
    return clearance_field(ego, opponent, size).min(axis=(1, 2))


def clearance_field(ego: np.ndarray, opponent: np.ndarray, size: float) -> np.ndarray:
    """(K, P, n) clearance [m] of each ego path against each opponent path at each instant (see
    ``clearances``)."""
    half = 0.5 * size
    theta_ego = path_headings(ego)[:, None, :]  # (K, 1, n)
    theta_opp = path_headings(opponent)[None]  # (1, P, n)
    d = opponent[None, :, :, :] - ego[:, None, :, :]  # (K, P, n, 2)
    dx, dy = d[..., 0], d[..., 1]
    box_ego, box_opp = half_extent(theta_ego, size), half_extent(theta_opp, size)
    best = np.maximum(np.abs(dx) - box_ego - box_opp, np.abs(dy) - box_ego - box_opp)
    for own, other in ((theta_ego, theta_opp), (theta_opp, theta_ego)):
        turn = other - own  # the other footprint's heading in this one's frame
        spread = half * (np.abs(np.cos(turn)) + np.abs(np.sin(turn)))
        c, s = np.cos(own), np.sin(own)
        along = np.abs(dx * c + dy * s) - half - spread
        across = np.abs(dy * c - dx * s) - half - spread
        best = np.maximum(best, np.maximum(along, across))
    return best


def safe_reply(reward_row: np.ndarray, safe: np.ndarray, clearance: np.ndarray) -> int:
    """The ego's best candidate against one opponent candidate, among the safe ones.

    reward_row: R^o[i_opp, :] [m] (the ego minimises it); safe: (C,) bool mask; clearance: (C,)
    clearances [m]. Rewards equal on the 1e-9 m grid tie, ties go to the lowest index (as
    ``levelk.solve_levels``). With no safe candidate: the one with the largest clearance.
    """
    if not safe.any():
        return int(np.argmax(np.round(clearance, 9)))
    scaled = np.rint(reward_row * 1e9)
    scaled[~safe] = np.inf
    return int(np.argmin(scaled))


def give_way_gap(limits: tuple[float, float], config: SafetyConfig) -> float:
    """Bumper gap [m] below which the ego gives way: what an opponent at its top speed closes on the
    ego at its own in ``yield_s``, plus the margin. limits: (ego, opponent) v_max [m/s]."""
    return max(limits[1] - limits[0], 0.0) * config.yield_s + config.margin


def footprint_reach(size: float) -> float:
    """Largest distance [m] between the centres of two square footprints of side ``size`` [m] that
    touch, whatever their headings: two half-diagonals, size * sqrt 2."""
    return size * math.sqrt(2.0)


def bumper_gap(ego: RobotState, opponent: RobotState, size: float) -> float:
    """Longitudinal gap [m] between the boxes around the two turned footprints of side ``size`` [m]:
    the ego's back to the opponent's front."""
    return ego.x - opponent.x - half_extent(ego.theta, size) - half_extent(opponent.theta, size)


@functools.lru_cache(maxsize=16)
def lateral_map(duration_s: float, points: int, dt: float) -> np.ndarray:
    """(3, points, 6) map from (y0, vy0, ay0, target, 0, 0) to the position, velocity and
    acceleration of a quintic reaching (target, 0, 0) in ``duration_s`` [s] and held there,
    sampled every ``dt`` [s]."""
    T = duration_s
    inverse = np.linalg.inv(quintic_conditions(T))
    t = np.minimum(np.arange(points) * dt, T)[:, None]
    powers = np.arange(6)
    position = t**powers
    velocity = powers * np.where(powers >= 1, t ** np.maximum(powers - 1, 0), 0.0)
    acceleration = powers * (powers - 1) * np.where(powers >= 2, t ** np.maximum(powers - 2, 0), 0.0)
    mapping = np.stack((position, velocity, acceleration)) @ inverse
    held = np.arange(points) * dt >= T
    mapping[:, held] = 0.0
    mapping[0, held, 3] = 1.0  # exactly the target, at rest
    mapping.setflags(write=False)
    return mapping


def escape_samples(
    library: CandidateLibrary,
    state: RobotState,
    *,
    v_max: float,
    targets: tuple[float, ...],
    config: SafetyConfig,
) -> np.ndarray:
    """(len(targets), 3, N_t, 2) samples of the give-way references to each lateral target [m]: the
    library's fastest longitudinal profile (largest a_set) and a quintic to the target in
    ``escape_s``, held there."""
    base = library.single(
        state, v_max=v_max, acceleration=float(library.accelerations.max()), target=targets[0]
    ).samples
    samples = np.repeat(base[None], len(targets), axis=0)
    vy, ay = state.velocity()[1], state.acceleration()[1]
    boundary = np.zeros((6, len(targets)))
    boundary[:3] = np.array([[state.y], [vy], [ay]])
    boundary[3] = targets
    mapping = lateral_map(config.escape_s, library.points, library.dt)
    samples[:, :, :, 1] = np.moveaxis(mapping @ boundary, -1, 0)
    return samples


def escape_trajectory(
    library: CandidateLibrary, state: RobotState, *, v_max: float, target_y: float, config: SafetyConfig
) -> Trajectory:
    """The give-way reference to ``target_y`` [m] (``escape_samples`` for one target)."""
    return Trajectory(escape_samples(library, state, v_max=v_max, targets=(target_y,), config=config)[0])


def turning_lateral(state: RobotState, duration_s: float) -> float:
    """Lateral position [m] of a robot that keeps its speed [m/s] and turn rate [rad/s] for
    ``duration_s`` [s] (an arc; a straight line when it does not turn)."""
    if abs(state.w) < 1e-9:
        return float(state.y + state.v * np.sin(state.theta) * duration_s)
    turned = state.theta + state.w * duration_s
    return float(state.y + state.v / state.w * (np.cos(state.theta) - np.cos(turned)))


def give_way_side(ego_y: float, opponent_y: float, track: TrackConfig) -> float:
    """The track edge [m] (robot centre at the wall) on the ego's side of the opponent's lateral
    position ``opponent_y`` [m] (ties: the side with more room)."""
    if ego_y > opponent_y or (ego_y == opponent_y and track.y_max - ego_y >= ego_y - track.y_min):
        return track.y_max
    return track.y_min


def state_on(trajectory: Trajectory, index: int) -> RobotState:
    """The robot state on ``trajectory`` at sample ``index`` (the last one past its end): position
    [m], heading and speed from the velocity, turn rate and tangential acceleration from both."""
    j = min(index, trajectory.samples.shape[1] - 1)
    (x, y), (vx, vy), (ax, ay) = trajectory.samples[:, j]
    speed_sq = vx * vx + vy * vy
    if speed_sq < 1e-12:
        return RobotState(float(x), float(y), 0.0)
    speed = float(np.sqrt(speed_sq))
    return RobotState(
        float(x),
        float(y),
        float(np.arctan2(vy, vx)),
        speed,
        float((vx * ay - vy * ax) / speed_sq),
        float((vx * ax + vy * ay) / speed),
    )

"""Level-K reasoning over one reward matrix (paper Sec. III-B, eq. 8-9).

Level 0 of a robot is its best candidate against the other robot held still at its current
position; level k is its best response to the other's level k-1. Ties go to the lowest index.
One call builds both robots' candidates, the (C+1) x (C+1) reward matrix whose last row and
column are the stationary robots, and every level's choice from it.
"""

from __future__ import annotations

import ctypes
import logging
import math
import shutil
import threading
from dataclasses import dataclass

import numpy as np

from controllers.config import Settings
from controllers.kinematics import RobotState
from controllers.trajectories import CandidateLibrary, Trajectory, longitudinal_target

log = logging.getLogger(__name__)

OPPONENT_LEVELS = 3
"""Opponent levels modelled: 0, 1, 2."""
EGO_LEVELS = 4
"""Ego levels computed: 0, 1, 2, 3 (0 only to reach opponent level 1)."""
ROBOTS = {"ego": 0, "opponent": 1}
REMEMBERED_GAMES = 4
"""Games a model remembers: one per chaser of the largest race (3) and one spare."""
"""A robot's name -> its index in the game's per-robot tables (any other name is a KeyError)."""


class GameModel:
    """The game's fixed linear structure for one settings object, built once.

    Everything the reward matrix needs but the lateral cap is linear in a feature vector of the
    two robots' states, f = [1, then per robot x, y, vx, vy, ax, ay, x_end(A), v_end(A)], so one
    precomputed matrix maps f to the longitudinal reward block and to all lateral gaps. A
    candidate's x depends only on its acceleration and its y only on its lateral target, so the
    blocks are over the A distinct accelerations and the Y distinct targets (plus a stationary
    profile each), and the (C+1) x (C+1) matrix is gathered from them.

    compiled: 'auto' (the C features and level choices of ``controllers.game_compiled`` when gcc
    is on PATH, as for the MPC; else numpy), 'yes' (required; a cached library will do) or 'no'
    (numpy). Both give the same numbers bit for bit; ``compiled`` (bool) says which one runs.
    A model may be shared between threads (the C path locks its buffers).
    """

    def __init__(self, library: CandidateLibrary, settings: Settings, *, compiled: str = "auto"):
        if compiled not in ("auto", "yes", "no"):
            raise ValueError(f"compiled must be 'auto', 'yes' or 'no', got {compiled!r}")
        self.library = library
        self.settings = settings
        self.na, self.ny = len(library.accelerations), len(library.targets)
        self._accelerations = library.accelerations.tolist()
        self.per_robot = 6 + 2 * self.na
        self.features = 1 + 2 * self.per_robot
        identity = np.eye(self.features)
        # Probe the linear maps with unit feature vectors: exact, since they are linear.
        self.boundary_map = np.stack([self._boundary(e) for e in identity], axis=2)
        """(6, columns, features): f -> boundary values of every profile of both robots."""
        rows = [self._linear_rewards(e) for e in identity]
        self.reward_map = np.stack(rows, axis=1)
        """(L + G, features): f -> longitudinal block (A+1)^2, then lateral gaps N_t (Y+1)^2 [m]."""
        self.long_size = (self.na + 1) ** 2
        self.lat_shape = (library.points, (self.ny + 1) ** 2)
        self.a1, self.y1 = self.na + 1, self.ny + 1
        w = settings.reward
        self._limits = (settings.ego.v_max, settings.opponent.v_max)
        self._block, self._track_width = w.block, w.track_width
        self._last: list[tuple[RobotState, RobotState, Game]] = []
        lib = library
        self.profile_columns = tuple(
            (
                [robot * (self.a1 + self.y1) + lib.grid_acceleration_index[c] for c in range(lib.count)],
                [robot * (self.a1 + self.y1) + self.a1 + lib.grid_target_index[c] for c in range(lib.count)],
            )
            for robot in (0, 1)
        )
        """Per robot (ego 0, opponent 1): each candidate's x and y profile column in ``Game.boundary``."""
        self._native: _NativeGame | None = None
        if compiled == "yes" or (compiled == "auto" and shutil.which("gcc")):
            try:
                self._native = _NativeGame(self)
            except Exception as exc:
                if compiled == "yes":
                    raise RuntimeError(f"compiled='yes' but the C game is unavailable: {exc}") from exc
                log.warning("level-K game in C unavailable (%s); using numpy", exc)
        self.compiled = self._native is not None

    def play(self, ego: RobotState, opponent: RobotState) -> Game:
        """``play(self, ego=ego, opponent=opponent)``, remembered for the last ``REMEMBERED_GAMES``
        pairs of state objects.

        The ego and a level-K opponent that decide at the same step play the very same game (both
        model the ego as 'ego'); the second one gets the first one's result (in a race of several
        chasers the ego plays one game per chaser, and each chaser finds its own). States are
        immutable, so the same two objects always give the same game.
        """
        remembered = self._last
        for pair_ego, pair_opponent, game in tuple(remembered):  # a snapshot: threads may share it
            if pair_ego is ego and pair_opponent is opponent:
                return game
        game = play(self, ego=ego, opponent=opponent)
        remembered.append((ego, opponent, game))
        if len(remembered) > REMEMBERED_GAMES:
            del remembered[0]
        return game

    def forget(self) -> None:
        """Drop the remembered games (e.g. to time a decision from scratch)."""
        self._last.clear()

    def feature_vector(self, ego: RobotState, opponent: RobotState) -> np.ndarray:
        """f for this pair of states (plain Python on purpose: numpy costs more on 20 numbers)."""
        horizon, accelerations = self.library.horizon_s, self._accelerations
        values = [1.0]
        for state, v_max in zip((ego, opponent), self._limits, strict=True):
            c, sn = math.cos(state.theta), math.sin(state.theta)
            v, a, x = state.v, state.a, state.x
            turn = v * state.w
            vx = v * c
            values += (x, state.y, vx, v * sn, a * c - turn * sn, a * sn + turn * c)
            distance, v_end = longitudinal_target(vx, accelerations, horizon, v_max)
            values += [x + d for d in distance]
            values += v_end
        return np.array(values)

    def _unpack(self, f: np.ndarray, robot: int) -> tuple[np.ndarray, ...]:
        o = 1 + robot * self.per_robot
        x, y, vx, vy, ax, ay = f[o : o + 6]
        return x, y, vx, vy, ax, ay, f[o + 6 : o + 6 + self.na], f[o + 6 + self.na : o + 6 + 2 * self.na]

    def _boundary(self, f: np.ndarray) -> np.ndarray:
        """(6, columns) boundary values, per robot: A longitudinal, stationary, Y lateral, stationary."""
        columns = []
        targets = self.library.targets
        for robot in (0, 1):
            x, y, vx, vy, ax, ay, x_end, v_end = self._unpack(f, robot)
            one = f[0]
            for a in range(self.na):
                columns.append([x, vx, ax, x_end[a], v_end[a], 0.0])
            columns.append([x, 0.0, 0.0, x, 0.0, 0.0])
            for target in targets:
                columns.append([y, vy, ay, target * one, 0.0, 0.0])
            columns.append([y, 0.0, 0.0, y, 0.0, 0.0])
        return np.array(columns, dtype=float).T

    def _linear_rewards(self, f: np.ndarray) -> np.ndarray:
        lib, w = self.library, self.settings.reward
        a1, y1 = self.na + 1, self.ny + 1
        positions = lib.position_map @ self._boundary(f)
        ego_x, ego_y = positions[:, :a1], positions[:, a1 : a1 + y1]
        opp_x, opp_y = positions[:, a1 + y1 : 2 * a1 + y1], positions[:, 2 * a1 + y1 :]
        opp_start = self._unpack(f, 1)[0]
        position = (opp_x - opp_start).sum(axis=0)[:, None] + 0.0 * ego_x[0][None, :]
        relative = opp_x.sum(axis=0)[:, None] - ego_x.sum(axis=0)[None, :]
        longitudinal = w.position * position + w.relative * relative
        gaps = opp_y[:, :, None] - ego_y[:, None, :]
        return np.concatenate((longitudinal.ravel(), gaps.ravel()))

    def reward_matrix(self, f: np.ndarray) -> np.ndarray:
        """The opponent's reward R^o (C+1, C+1) [m] for features f; last row/column stationary."""
        return self.reward_from_products(self.reward_map @ f)

    def reward_from_products(self, out: np.ndarray) -> np.ndarray:
        """R^o from ``reward_map @ f`` (the longitudinal block, then every lateral gap)."""
        gaps = np.abs(out[self.long_size :].reshape(self.lat_shape))
        np.minimum(gaps, self._track_width, out=gaps)
        lateral = gaps.sum(axis=0)
        if self._block != 1.0:  # w3 = 1 (the paper's) needs no product: x * 1.0 == x
            lateral = self._block * lateral
        lib = self.library
        return out[: self.long_size][lib.pair_long_index] + lateral[lib.pair_lat_index]


@dataclass(slots=True)
class Game:
    """Both robots' candidates and the level-K choices at one decision.

    features: the model's feature vector of the two states; boundary: (6, columns) boundary values
    of every profile of both robots (see ``GameModel._boundary``); reward: (C, C) opponent's reward
    R^o[i_opp, i_ego] [m]; opponent_choice[k]: candidate of the level-k opponent (k = 0..2);
    ego_choice[k]: candidate of the level-k ego (k = 0..3); stationary: (C,) R^o of the opponent
    standing still against each ego candidate [m] (the row the ego's level 0 answers).
    """

    model: GameModel
    features: np.ndarray
    boundary: np.ndarray
    reward: np.ndarray
    opponent_choice: tuple[int, ...]
    ego_choice: tuple[int, ...]
    stationary: np.ndarray | None = None

    def _columns(self, robot: int, candidates: tuple[int, ...] | list[int] | range) -> np.ndarray:
        """(6, 2 n) boundary values: the n candidates' x profiles, then their y profiles."""
        x_column, y_column = self.model.profile_columns[robot]
        return self.boundary[:, [x_column[c] for c in candidates] + [y_column[c] for c in candidates]]

    def trajectories(self, robot: str, candidates: list[int]) -> list[Trajectory]:
        """The candidates of 'ego' or 'opponent' as trajectories, sampled in one product."""
        n = len(candidates)
        samples = self.model.library.sample(self._columns(ROBOTS[robot], candidates))
        return [Trajectory(samples[:, :, [i, n + i]]) for i in range(n)]

    def candidate_positions(self, robot: str) -> np.ndarray:
        """(C, N_t, 2) positions [m] of every candidate of 'ego' or 'opponent'."""
        c = self.model.library.count
        positions = self.model.library.position_map @ self._columns(ROBOTS[robot], range(c))
        return positions.reshape(len(positions), 2, c).transpose(2, 0, 1)

    def opponent_trajectory(self, level: int) -> Trajectory:
        """The level-``level`` opponent's candidate."""
        return self.trajectories("opponent", [self.opponent_choice[level]])[0]

    def opponent_predictions(self) -> np.ndarray:
        """(3, N_t, 2) positions of the level-0, 1, 2 opponents [m]."""
        n = len(self.opponent_choice)
        positions = self.model.library.position_map @ self._columns(1, self.opponent_choice)
        # [level, j, axis] = positions[j, axis * n + level]
        return positions.reshape(len(positions), 2, n).transpose(2, 0, 1).copy()


def solve_levels(reward: np.ndarray) -> tuple[tuple[int, ...], tuple[int, ...]]:
    """Level choices from the opponent's reward R^o of shape (C+1, C+1), last row/column stationary.

    Returns (opponent_choice for levels 0..2, ego_choice for levels 0..3). The opponent maximises
    R^o, the ego maximises -R^o (minimises R^o); rewards equal within 1e-9 m are ties, and ties
    go to the lowest index.

    "Equal within 1e-9 m" means equal once rounded to the 1e-9 m grid, as ``np.round(reward, 9)``
    rounds. The choices compare the grid indices rint(R * 1e9) instead, which ``np.round`` then
    divides by 1e9: for every |R| < 8e6 m that division keeps distinct indices distinct and in
    order (their spacing, 1e-9, exceeds the spacing of doubles there), so the choices are the
    same, one numpy call cheaper.
    """
    r = reward * 1e9
    np.rint(r, out=r)
    c = r.shape[0] - 1
    game = r[:c, :c]
    opponent_reply = game.argmax(axis=0).tolist()  # best opponent candidate per ego candidate
    ego_reply = game.argmin(axis=1).tolist()  # best ego candidate per opponent candidate
    opponent = [int(r[:c, c].argmax())]
    ego = [int(r[c, :c].argmin())]
    while len(ego) < EGO_LEVELS:
        previous_opponent = opponent[-1]
        if len(opponent) < OPPONENT_LEVELS:
            opponent.append(opponent_reply[ego[-1]])
        ego.append(ego_reply[previous_opponent])
    return tuple(opponent), tuple(ego)


class _NativeGame:
    """The C features and level choices for one model, with preallocated buffers (one caller at a
    time: a lock guards them, so a model shared by threads stays correct)."""

    def __init__(self, model: GameModel):
        from controllers import game_compiled

        lib = game_compiled.load()
        library, s = model.library, model.settings
        c = library.count
        self.model = model
        self.params = np.array(
            [model.na, library.horizon_s, *model._limits, *model._accelerations], dtype=float
        )
        self.f = np.zeros(model.features)
        self.out = np.zeros(model.reward_map.shape[0])
        self.dims = np.array(
            [model.long_size, *model.lat_shape, c, OPPONENT_LEVELS, EGO_LEVELS], dtype=np.int64
        )
        self.weights = np.array([s.reward.block, s.reward.track_width], dtype=float)
        self.pair_long = np.ascontiguousarray(library.pair_long_index, dtype=np.int64)
        self.pair_lat = np.ascontiguousarray(library.pair_lat_index, dtype=np.int64)
        self.lateral = np.zeros(model.lat_shape[1])
        self.reward = np.zeros((c + 1, c + 1))
        self.scaled = np.zeros((c + 1, c + 1))
        self.choices = np.zeros(OPPONENT_LEVELS + EGO_LEVELS, dtype=np.int64)
        address = ctypes.c_void_p
        self._features = lib.racelab_game_features
        self._feature_args = (address(self.params.ctypes.data), address(self.f.ctypes.data))
        self._levels = lib.racelab_game_levels
        self._level_args = tuple(
            address(a.ctypes.data)
            for a in (
                self.out,
                self.dims,
                self.weights,
                self.pair_long,
                self.pair_lat,
                self.lateral,
                self.reward,
                self.scaled,
                self.choices,
            )
        )
        self._lock = threading.Lock()

    def levels(self, out: np.ndarray) -> tuple[np.ndarray, tuple[int, ...], tuple[int, ...]]:
        """``reward_from_products`` and ``solve_levels`` in C, for the products ``out``."""
        with self._lock:
            self.out[:] = out
            self._levels(*self._level_args)
            choices = self.choices.tolist()
            return self.reward.copy(), tuple(choices[:OPPONENT_LEVELS]), tuple(choices[OPPONENT_LEVELS:])

    def play(self, ego: RobotState, opponent: RobotState) -> Game:
        model = self.model
        with self._lock:
            self._features(
                ego.x, ego.y, ego.theta, ego.v, ego.w, ego.a,
                opponent.x, opponent.y, opponent.theta, opponent.v, opponent.w, opponent.a,
                *self._feature_args,
            )  # fmt: skip
            np.matmul(model.reward_map, self.f, out=self.out)  # the numpy path's own product
            self._levels(*self._level_args)
            features, reward = self.f.copy(), self.reward.copy()
            choices = self.choices.tolist()
        c = model.library.count
        return Game(
            model,
            features,
            model.boundary_map @ features,
            reward[:c, :c],
            tuple(choices[:OPPONENT_LEVELS]),
            tuple(choices[OPPONENT_LEVELS:]),
            reward[c, :c],
        )


def play(model: GameModel, *, ego: RobotState, opponent: RobotState) -> Game:
    """Candidates of both robots, the reward matrix and every level's choice at this state."""
    if model._native is not None:
        return model._native.play(ego, opponent)
    return play_numpy(model, ego=ego, opponent=opponent)


def play_numpy(model: GameModel, *, ego: RobotState, opponent: RobotState) -> Game:
    """``play`` on the numpy path, whatever the model's ``compiled`` (the reference for the C one)."""
    features = model.feature_vector(ego, opponent)
    reward = model.reward_matrix(features)
    opponent_choice, ego_choice = solve_levels(reward)
    c = model.library.count
    return Game(
        model,
        features,
        model.boundary_map @ features,
        reward[:c, :c],
        opponent_choice,
        ego_choice,
        reward[c, :c],
    )


def summed_reply(rows: list[np.ndarray], weights: list[float] | None = None) -> int:
    """The ego's best candidate against several opponents at once: the one that minimises the sum
    of their rewards R^o [m] (each row: one opponent's reward against every ego candidate), each
    times its weight (default 1), compared on the 1e-9 m grid, ties to the lowest index (the rule
    of ``solve_levels``)."""
    if weights is not None:
        rows = [w * row for w, row in zip(weights, rows, strict=True)]
    total = rows[0] if len(rows) == 1 else np.sum(rows, axis=0)
    return int(np.rint(total * 1e9).argmin())


def summed_ego_levels(games: list[Game], weights: list[float] | None = None) -> tuple[int, ...]:
    """The ego's level-0..3 candidates against several opponents, one game per opponent.

    Level 0 answers every opponent standing still, level k every opponent's own level-(k-1)
    choice (each opponent's level k-1 best-responds to the ego in its two-robot game): the summed
    reward (``summed_reply``, with the opponents' ``weights``). With one game this is that game's
    ``ego_choice``.
    """
    ego = [summed_reply([g.stationary for g in games], weights)]
    for k in range(1, EGO_LEVELS):
        ego.append(summed_reply([g.reward[g.opponent_choice[k - 1]] for g in games], weights))
    return tuple(ego)

"""A plain, slow reference of one ego decision, written from the paper and controllers/README.md.

It imports nothing from ``controllers/`` or ``app/`` on purpose: every number (the paper's and the
README's decisions) is written out here again, every quintic is solved on its own, every reward
is a loop over candidate pairs, and every argmax is a scan. ``tests/controllers/test_reference.py``
replays the real engine's traces through it decision by decision.

States are ``[x, y, theta, v, w, a]`` (m, m, rad, m/s, rad/s, m/s^2) as the traces write them.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass, field

import numpy as np

DT = 0.2
"""Sample time [s]."""
HORIZON_S = 5.0
"""t_T [s]."""
POINTS = 25
"""N_t = t_T / dt sampled points, offsets 0 .. 4.8 s."""
ACCELERATIONS = (-0.05, 0.0, 0.05)
"""a_set [m/s^2]; candidate c = i_a * 3 + i_y."""
TARGETS = (1.0, 1.5, 2.0)
"""y_T [m]."""
V_MAX_EGO, V_MAX_OPPONENT = 0.60, 0.61
"""Speed limits [m/s]."""
W_POSITION, W_RELATIVE, W_BLOCK, T_W = 1.0, 0.5, 1.0, 0.3
"""Reward weights (eq. 7) and the lateral cap t_w [m]."""
TIE = 1e-9
"""Match distances closer than this [m] to the smallest are equal (rewards: see ``first_best``)."""
DELTA_P, WINDOW = 0.5, 5
"""Belief increment and the N_p compared steps."""
PC_LIM, PC_STEP = 0.2, 0.05
"""Alg. 1's limit and increment of P_c."""
DECISION_STEPS = 5
"""The ego decides every 1 s = 5 steps."""


def quintic_samples(start: tuple[float, float, float], end: tuple[float, float, float]) -> np.ndarray:
    """Positions at t = 0, dt, .. of the quintic with (p, p', p'') = ``start`` at 0 and ``end`` at t_T."""
    T = HORIZON_S
    rows = [
        [1, 0, 0, 0, 0, 0],
        [0, 1, 0, 0, 0, 0],
        [0, 0, 2, 0, 0, 0],
        [1, T, T**2, T**3, T**4, T**5],
        [0, 1, 2 * T, 3 * T**2, 4 * T**3, 5 * T**4],
        [0, 0, 2, 6 * T, 12 * T**2, 20 * T**3],
    ]
    a = np.linalg.solve(np.array(rows, dtype=float), np.array([*start, *end], dtype=float))
    t = np.arange(POINTS) * DT
    return sum(a[i] * t**i for i in range(6))


def speed_profile_distance(v0: float, a_set: float, v_max: float) -> tuple[float, float]:
    """Distance [m] and end speed [m/s] of v(t) = clip(v0 + a_set t, 0, v_max) over [0, t_T].

    The clipped line is linear between the instants it crosses 0 or v_max, so the trapezoid rule
    on those pieces is exact.
    """

    def speed(t: float) -> float:
        return min(max(v0 + a_set * t, 0.0), v_max)

    cuts = [0.0, HORIZON_S]
    if a_set != 0.0:
        cuts += [t for t in ((0.0 - v0) / a_set, (v_max - v0) / a_set) if 0.0 < t < HORIZON_S]
    cuts.sort()
    distance = sum((speed(t0) + speed(t1)) / 2 * (t1 - t0) for t0, t1 in itertools.pairwise(cuts))
    return distance, speed(HORIZON_S)


def candidates(state: list[float], v_max: float) -> list[np.ndarray]:
    """The 9 candidates of a robot, each (25, 2) positions [m], in grid order."""
    x, y, theta, v, w, a = state
    vx, vy = v * math.cos(theta), v * math.sin(theta)
    # tangential a along the heading plus centripetal v w across it
    ax = a * math.cos(theta) - v * w * math.sin(theta)
    ay = a * math.sin(theta) + v * w * math.cos(theta)
    lateral = [quintic_samples((y, vy, ay), (y_t, 0.0, 0.0)) for y_t in TARGETS]
    out = []
    for a_set in ACCELERATIONS:
        distance, v_end = speed_profile_distance(vx, a_set, v_max)
        xs = quintic_samples((x, vx, ax), (x + distance, v_end, 0.0))
        out += [np.stack([xs, ys], axis=1) for ys in lateral]
    return out


def standing(state: list[float]) -> np.ndarray:
    """A robot held still at its current position for all 25 points (level 0's other robot)."""
    return np.tile([state[0], state[1]], (POINTS, 1))


def opponent_reward(opponent: np.ndarray, ego: np.ndarray) -> float:
    """R^o (eq. 6-7) of one opponent path against one ego path, each (25, 2) [m]."""
    r_pos = np.sum(opponent[:, 0] - opponent[0, 0])
    r_rel = np.sum(opponent[:, 0] - ego[:, 0])
    r_block = np.sum(np.minimum(np.abs(opponent[:, 1] - ego[:, 1]), T_W))
    return float(W_POSITION * r_pos + W_RELATIVE * r_rel + W_BLOCK * r_block)


def first_best(values: list[float], sign: float) -> int:
    """Lowest index of the largest ``sign * value`` (sign -1: the smallest), compared on the 1e-9 m
    grid: two rewards tie when they round to the same 9 decimals (controllers/README.md)."""
    grid = [round(sign * v, 9) for v in values]
    return grid.index(max(grid))


@dataclass
class Levels:
    """Both robots' candidates and each level's choice at one decision."""

    ego_paths: list[np.ndarray]
    opponent_paths: list[np.ndarray]
    ego_choices: list[int]
    opponent_choices: list[int]


def play(ego: list[float], opponent: list[float]) -> Levels:
    """Level 0 against the other robot standing still, then level k against the other's k-1."""
    ego_paths, opponent_paths = candidates(ego, V_MAX_EGO), candidates(opponent, V_MAX_OPPONENT)

    def opponent_best_against(ego_path):  # the opponent maximises R^o
        return first_best([opponent_reward(o, ego_path) for o in opponent_paths], +1.0)

    def ego_best_against(opponent_path):  # the ego maximises R^e = -R^o
        return first_best([opponent_reward(opponent_path, e) for e in ego_paths], -1.0)

    opp = [opponent_best_against(standing(ego))]
    eg = [ego_best_against(standing(opponent))]
    for k in (1, 2, 3):
        eg.append(ego_best_against(opponent_paths[opp[k - 1]]))
        if k < 3:
            opp.append(opponent_best_against(ego_paths[eg[k - 1]]))
    return Levels(ego_paths, opponent_paths, eg, opp)


@dataclass
class Decision:
    """What the reference decides at one step (the trace's decision fields)."""

    belief: list[float]
    distances: list[float] | None
    matched: list[int] | None
    k_star: int
    k_fail: int
    potential: float
    ego_choices: list[int]
    opponent_choices: list[int]
    best: np.ndarray
    fail_safe: np.ndarray
    mixed: np.ndarray
    predicted: np.ndarray


def argmax_low(values: list[float]) -> int:
    return max(range(len(values)), key=lambda k: (values[k], -k))


@dataclass
class ReferenceEgo:
    """The paper's ego decision by decision; ``mixing=False`` is the conventional baseline."""

    mixing: bool
    belief: list[float] = field(default_factory=lambda: [1 / 3, 1 / 3, 1 / 3])
    potential: float = 0.0
    predicted: np.ndarray | None = None
    """(3, 25, 2) level-0/1/2 opponent paths of the previous decision."""

    def decide(self, ego: list[float], opponent: list[float], opponent_past: np.ndarray) -> Decision:
        """One decision from both states and the opponent's positions at the last WINDOW steps.

        opponent_past: (WINDOW, 2) positions [m] at the steps since the previous decision, which
        are the instants of the previous predictions' first WINDOW points.
        """
        game = play(ego, opponent)
        before = argmax_low(self.belief)
        distances = matched = None
        if self.predicted is not None:
            distances = [
                sum(math.dist(opponent_past[j], self.predicted[k, j]) for j in range(WINDOW))
                for k in range(3)
            ]
            low = min(distances)
            matched = [k for k in range(3) if distances[k] <= low + TIE]
            if len(matched) < 3:  # all three equal: the observation says nothing
                raised = [p + (DELTA_P if k in matched else 0.0) for k, p in enumerate(self.belief)]
                self.belief = [p / sum(raised) for p in raised]
        k_star = argmax_low(self.belief)
        k_fail = min((k for k in range(3) if k != k_star), key=lambda k: (self.belief[k], k))
        if self.mixing:
            step = -PC_LIM if k_star != before else PC_STEP
            self.potential = min(max(self.potential + step, 0.0), PC_LIM)
        best = game.ego_paths[game.ego_choices[k_star + 1]]
        fail_safe = game.ego_paths[game.ego_choices[k_fail + 1]]
        mixed = (1 - self.potential) * best + self.potential * fail_safe
        self.predicted = np.array([game.opponent_paths[c] for c in game.opponent_choices])
        return Decision(
            belief=list(self.belief),
            distances=distances,
            matched=matched,
            k_star=k_star,
            k_fail=k_fail,
            potential=self.potential,
            ego_choices=game.ego_choices,
            opponent_choices=game.opponent_choices,
            best=best,
            fail_safe=fail_safe,
            mixed=mixed,
            predicted=self.predicted,
        )

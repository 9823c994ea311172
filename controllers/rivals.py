"""What the ego keeps about each chaser of a race against several (controllers/README.md,
Several chasers): one belief (eq. 10) and one level-change potential (Alg. 1) per chaser, and
which chaser is the most threatening."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from controllers.belief import (
    best_matches,
    estimated_level,
    initial_belief,
    least_likely_level,
    match_distances,
    update_belief,
)
from controllers.config import Settings
from controllers.kinematics import RobotState
from controllers.levelk import Game
from controllers.mixing import update_potential
from controllers.records import fast_init

DISCOUNT_M = 1.0
"""How fast a chaser's weight in the ego's summed game falls with how much farther back it is
than the most threatening one [m] (``weights``)."""


@dataclass
class Rival:
    """The ego's running model of one chaser: belief P over its levels 0..2 [-], its level-change
    potential P_c [-] and the level-0/1/2 predictions (3, N_t, 2) [m] of the last decision."""

    belief: np.ndarray = field(default_factory=initial_belief)
    potential: float = 0.0
    predictions: np.ndarray | None = None


@fast_init
@dataclass(frozen=True)
class RivalDecision:
    """One chaser's part of an ego decision: the belief after this decision's update [-], the match
    distances [m] and matched levels (None at the first decision), k*, k_fail, P_c [-] and the
    game against this chaser."""

    belief: np.ndarray
    distances: np.ndarray | None
    matched: np.ndarray | None
    estimated_level: int
    fail_level: int
    potential: float
    game: Game


def observe(
    rival: Rival,
    game: Game,
    path: np.ndarray,
    *,
    step: int,
    previous_step: int,
    mixing: bool,
    settings: Settings,
) -> RivalDecision:
    """Update one chaser's belief from its real positions ``path`` (steps 0..step) against the
    predictions of the decision at ``previous_step``, then its P_c (when ``mixing``), exactly as
    the two-robot controller does (controllers/README.md, Level estimation and Adaptive mixing);
    keep this decision's predictions. Returns the chaser's part of the decision."""
    previous_level = estimated_level(rival.belief)
    distances = matched = None
    if rival.predictions is not None:
        n = min(settings.belief.window_steps, step - previous_step)
        real = path[step - n : step]
        first = step - n - previous_step
        distances = match_distances(real, rival.predictions[:, first : first + n, :])
        matched = best_matches(distances, settings.belief.tie_tolerance)
        rival.belief = update_belief(rival.belief, distances, settings.belief)
    k_star = estimated_level(rival.belief)
    k_fail = least_likely_level(rival.belief, k_star)
    if mixing:
        rival.potential = update_potential(
            rival.potential, level_changed=k_star != previous_level, config=settings.mixing
        )
    rival.predictions = game.opponent_predictions()
    return RivalDecision(rival.belief.copy(), distances, matched, k_star, k_fail, rival.potential, game)


def still_behind(ego: RobotState, chasers: tuple[RobotState, ...]) -> list[int]:
    """Indices of the chasers not ahead of the ego (x <= the ego's x); all of them when none is."""
    behind = [i for i, chaser in enumerate(chasers) if chaser.x <= ego.x]
    return behind or list(range(len(chasers)))


def threat(ego: RobotState, chasers: tuple[RobotState, ...]) -> int:
    """The most threatening chaser: of those still behind (``still_behind``), the one with the
    smallest longitudinal gap to passing (ego x minus its x [m]); when every one got past, the
    nearest; ties to the lowest index."""
    behind = still_behind(ego, chasers)
    gaps = [round(abs(ego.x - chasers[i].x), 9) for i in behind]
    return behind[gaps.index(min(gaps))]


def weights(ego: RobotState, chasers: tuple[RobotState, ...], behind: list[int], most: int) -> list[float]:
    """Each chaser's weight in the ego's summed game, for the chasers ``behind`` (in that order):
    exp(-(g_i - g_most) / ``DISCOUNT_M``), g the gap to passing (ego x minus its x [m]) and
    ``most`` the most threatening chaser (``threat``): 1 for it and for any chaser level with it,
    0.37 for one a metre farther back."""
    gap = ego.x - chasers[most].x
    return [math.exp(-max(ego.x - chasers[i].x - gap, 0.0) / DISCOUNT_M) for i in behind]

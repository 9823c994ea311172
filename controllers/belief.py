"""Online estimate of the opponent's reasoning level (paper Sec. IV-A, eq. 10)."""

from __future__ import annotations

import numpy as np

from controllers.config import BeliefConfig


def initial_belief(levels: int = 3) -> np.ndarray:
    """Even belief over the opponent levels 0..levels-1 [-]."""
    return np.full(levels, 1.0 / levels)


def match_distances(real: np.ndarray, predicted: np.ndarray) -> np.ndarray:
    """Distance of the real past path to each level's prediction [m].

    real: (n, 2) opponent positions [m]; predicted: (levels, n, 2) positions predicted for the
    same instants. Returns (levels,) sums of point-wise Euclidean distances.
    """
    return np.sqrt(((predicted - real[None]) ** 2).sum(axis=2)).sum(axis=1)


def best_matches(distances: np.ndarray, tolerance: float) -> np.ndarray:
    """Boolean mask of the levels within ``tolerance`` [m] of the smallest distance."""
    return distances <= distances.min() + tolerance


def update_belief(belief: np.ndarray, distances: np.ndarray, config: BeliefConfig) -> np.ndarray:
    """Belief after one observation: every best-matching level gets +delta_p, then normalise.

    When every level matches equally the observation says nothing and the belief is unchanged.
    """
    matched = best_matches(distances, config.tie_tolerance)
    if matched.all():
        return belief.copy()
    updated = belief + config.delta_p * matched
    return updated / updated.sum()


def estimated_level(belief: np.ndarray) -> int:
    """argmax of the belief, ties to the lowest level."""
    values = belief.tolist()
    return values.index(max(values))


def least_likely_level(belief: np.ndarray, best: int) -> int:
    """argmin of the belief other than ``best``, ties to the lowest level."""
    values = belief.tolist()
    others = [k for k in range(len(values)) if k != best]
    return min(others, key=values.__getitem__)

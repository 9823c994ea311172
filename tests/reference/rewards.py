"""The reward terms of eq. 6-7 over candidate pairs, as plain array formulas (moved out of the product:
only tests used them; the game computes the same matrix through ``controllers.levelk.GameModel``).

All rewards are the opponent's; the game is zero-sum, so the ego's reward is their negative.
"""

from __future__ import annotations

import numpy as np


def reward_terms(
    opponent_x: np.ndarray, opponent_y: np.ndarray, ego_x: np.ndarray, ego_y: np.ndarray, track_width: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """R_pos, R_rel and R_block [m] for every pair (opponent candidate i, ego candidate j).

    opponent_x, opponent_y: (N_t, Co) positions [m], row 0 the current one.
    ego_x, ego_y: (N_t, Ce) positions [m].
    Returns three (Co, Ce) arrays:
      R_pos[i, j] = sum_t (x_o[t, i] - x_o[0, i]),
      R_rel[i, j] = sum_t (x_o[t, i] - x_e[t, j]),
      R_block[i, j] = sum_t min(|y_o[t, i] - y_e[t, j]|, t_w).
    """
    sum_o = opponent_x.sum(axis=0)
    sum_e = ego_x.sum(axis=0)
    points = opponent_x.shape[0]
    position = np.broadcast_to((sum_o - points * opponent_x[0])[:, None], (len(sum_o), len(sum_e)))
    relative = sum_o[:, None] - sum_e[None, :]
    gap = np.abs(opponent_y[:, :, None] - ego_y[:, None, :])
    block = np.minimum(gap, track_width).sum(axis=0)
    return position, relative, block


def opponent_reward(opponent_x, opponent_y, ego_x, ego_y, weights) -> np.ndarray:
    """The opponent's reward matrix R^o (Co, Ce) = w1 R_pos + w2 R_rel + w3 R_block [m].

    weights: anything with ``position``, ``relative``, ``block`` and ``track_width`` (e.g. the
    settings' ``reward`` section).
    """
    position, relative, block = reward_terms(opponent_x, opponent_y, ego_x, ego_y, weights.track_width)
    return weights.position * position + weights.relative * relative + weights.block * block

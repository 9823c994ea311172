"""JSON lines that describe a trial: one per ego decision and one per step (fields in README)."""

from __future__ import annotations

from typing import Any

import numpy as np

from app.race.multi import RaceStep
from app.race.trial import StepRecord
from controllers.ego import EgoDecision
from controllers.kinematics import RobotState

TIMING_FIELDS = ("decision_us", "solve_us", "wall_s")
"""Fields that hold measured wall times: the only ones two runs of one seed may differ in."""


def _state(state: RobotState) -> list[float]:
    return state.as_list()


def _points(array: np.ndarray) -> list[list[float]]:
    return np.asarray(array).tolist()


def _mpc(result: Any) -> dict[str, Any] | None:
    if result is None:
        return None
    return {"status": result.status, "iterations": result.iterations, "solve_us": result.solve_s * 1e6}


def decision_line(decision: EgoDecision, *, ego: RobotState, opponent: RobotState) -> dict[str, Any]:
    """A decision: states before it, belief, level estimate, P_c, the levels used and all references."""
    game = decision.game
    return {
        "type": "decision",
        "step": decision.step,
        "t": decision.time_s,
        "ego": _state(ego),
        "opponent": _state(opponent),
        "belief": decision.belief.tolist(),
        "distances": None if decision.distances is None else decision.distances.tolist(),
        "matched": None if decision.matched is None else [int(k) for k in np.flatnonzero(decision.matched)],
        "estimated_level": decision.estimated_level,
        "k_star": decision.estimated_level,
        "k_fail": decision.fail_level,
        "potential": decision.potential,
        "best_level": decision.best_level,
        "fail_safe_level": decision.fail_safe_level,
        "ego_choices": list(game.ego_choice),
        "opponent_choices": list(game.opponent_choice),
        "best": _points(decision.best.points()),
        "fail_safe": _points(decision.fail_safe.points()),
        "mixed": _points(decision.mixed.points()),
        "predicted": _points(game.opponent_predictions()),
        "decision_us": decision.decision_s * 1e6,
        "clearance": decision.clearance,
        "filtered": decision.filtered,
        "giving_way": decision.giving_way,
    }


def step_line(record: StepRecord) -> dict[str, Any]:
    """A step: states after it, both commands, the human-style inputs, MPC status, walls, outcome."""
    inputs = record.opponent_action.inputs
    return {
        "type": "step",
        "step": record.step,
        "t": record.time_s,
        "ego": _state(record.ego),
        "opponent": _state(record.opponent),
        "ego_u": [record.ego_action.v, record.ego_action.w],
        "opponent_u": [record.opponent_action.v, record.opponent_action.w],
        "opponent_inputs": None if inputs is None else [inputs.steering, inputs.throttle, inputs.brake],
        "ego_mpc": _mpc(record.ego_action.mpc),
        "opponent_mpc": _mpc(record.opponent_action.mpc),
        "wall_hits": list(record.wall_hits),
        "ego_giving_way": record.ego_action.giving_way,
        "outcome": record.outcome,
    }


def without_timings(line: dict[str, Any]) -> dict[str, Any]:
    """The line with every measured wall time removed, for comparing two runs."""
    cleaned = {}
    for key, value in line.items():
        if key in TIMING_FIELDS:
            continue
        cleaned[key] = without_timings(value) if isinstance(value, dict) else value
    return cleaned


def race_decision_line(
    decision: EgoDecision, *, ego: RobotState, chasers: tuple[RobotState, ...]
) -> dict[str, Any]:
    """A decision of a race against several chasers: ``decision_line`` of the most threatening
    chaser (``opponent``, ``belief``, ... are its), plus ``threat`` (its index), ``chasers`` (every
    chaser's state), ``summed_ego_choices`` (the ego's level-0..3 candidates of the summed game) and
    ``rivals``: per chaser its belief, distances, matched levels, k*, k_fail, P_c, level-0..2
    candidates and predictions."""
    line = decision_line(decision, ego=ego, opponent=chasers[decision.threat])
    rivals = []
    for part in decision.rivals:
        rivals.append(
            {
                "belief": part.belief.tolist(),
                "distances": None if part.distances is None else part.distances.tolist(),
                "matched": None if part.matched is None else [int(k) for k in np.flatnonzero(part.matched)],
                "k_star": part.estimated_level,
                "k_fail": part.fail_level,
                "potential": part.potential,
                "opponent_choices": list(part.game.opponent_choice),
                "predicted": _points(part.game.opponent_predictions()),
            }
        )
    line.update(
        threat=decision.threat,
        chasers=[_state(c) for c in chasers],
        summed_ego_choices=list(decision.ego_choices),
        rivals=rivals,
    )
    return line


def race_step_line(record: RaceStep) -> dict[str, Any]:
    """A step of a race against several chasers: states after it (``chasers`` in race order), every
    command, MPC status, walls (ego first), which chasers have passed, outcome and collided pair."""
    return {
        "type": "step",
        "step": record.step,
        "t": record.time_s,
        "ego": _state(record.ego),
        "chasers": [_state(c) for c in record.chasers],
        "ego_u": [record.ego_action.v, record.ego_action.w],
        "chasers_u": [[a.v, a.w] for a in record.chaser_actions],
        "ego_mpc": _mpc(record.ego_action.mpc),
        "chasers_mpc": [_mpc(a.mpc) for a in record.chaser_actions],
        "wall_hits": list(record.wall_hits),
        "ego_giving_way": record.ego_action.giving_way,
        "passed": list(record.passed),
        "outcome": record.outcome,
        "collided": None if record.collided is None else list(record.collided),
    }

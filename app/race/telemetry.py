"""A trial's telemetry (tick and decision rows, as ``schema.COLUMNS`` names them) from a Trial run.

Simulated studies store only each trial's summary. Their trials are deterministic given the
stored settings and seed, so ``recompute`` re-runs one to give the dashboard and the replay the
same ticks and decisions a live trial stores, and says whether the re-run reproduced the stored
outcome, time and final gap.
"""

from __future__ import annotations

import json
import math
import threading
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

from app.race.players import SIMULATED_OPPONENTS, Workshop, parse_opponent
from app.race.trial import StepRecord, Trial
from controllers.config import Settings

GAP_TOLERANCE_M = 1e-9
"""Largest difference of final gaps [m] that still counts as the same race."""


def tick_row(record: StepRecord) -> dict[str, Any]:
    """The ``ticks`` row of a simulated step (no human inputs, no clock lateness)."""
    e, o = record.ego, record.opponent
    ego_mpc, opponent_mpc = record.ego_action.mpc, record.opponent_action.mpc
    return {
        "step": record.step,
        "t": record.time_s,
        "ego_x": e.x,
        "ego_y": e.y,
        "ego_theta": e.theta,
        "ego_v": e.v,
        "ego_w": e.w,
        "opponent_x": o.x,
        "opponent_y": o.y,
        "opponent_theta": o.theta,
        "opponent_v": o.v,
        "opponent_w": o.w,
        "steering": None,
        "throttle": None,
        "brake": None,
        "input_seq": None,
        "input_age_s": None,
        "input_stale": 0,
        "ego_mpc_status": ego_mpc.status if ego_mpc else None,
        "opponent_mpc_status": opponent_mpc.status if opponent_mpc else None,
        "ego_solve_us": ego_mpc.solve_s * 1e6 if ego_mpc else None,
        "lateness_s": None,
        "wall_contact": record.wall_contact[1],
    }


def decision_row(decision: Any) -> dict[str, Any]:
    """The ``decisions`` row of an ego decision (belief, P_c, levels, the three references)."""
    return {
        "step": decision.step,
        "t": decision.time_s,
        "belief": decision.belief.tolist(),
        "potential": decision.potential,
        "estimated_level": decision.estimated_level,
        "fail_level": decision.fail_level,
        "best_level": decision.best_level,
        "fail_safe_level": decision.fail_safe_level,
        "best": decision.best.points().tolist(),
        "fail_safe": decision.fail_safe.points().tolist(),
        "mixed": decision.mixed.points().tolist(),
        "predicted": decision.game.opponent_predictions().tolist(),
        **rival_columns(decision),
    }


def rival_columns(decision: Any) -> dict[str, Any]:
    """The decision's ``threat`` and per-chaser ``rivals`` columns (belief, P_c, k*, k_fail of each
    chaser) against several chasers; nothing against one opponent (the columns stay NULL)."""
    rivals = getattr(decision, "rivals", ())
    if not rivals:
        return {}
    return {
        "threat": decision.threat,
        "rivals": [
            {
                "belief": rival.belief.tolist(),
                "potential": rival.potential,
                "estimated_level": rival.estimated_level,
                "fail_level": rival.fail_level,
            }
            for rival in rivals
        ],
    }


@dataclass
class Recomputed:
    """A re-run simulated trial: its rows, and whether it matched the stored result.

    outcome, time_s [s], final_gap [m]: the re-run's result; reproduced: the same outcome and
    time as stored and a final gap within ``GAP_TOLERANCE_M``.
    """

    ticks: list[dict[str, Any]] = field(default_factory=list)
    decisions: list[dict[str, Any]] = field(default_factory=list)
    outcome: str = ""
    time_s: float = 0.0
    final_gap: float = 0.0
    reproduced: bool = False


def can_recompute(trial: Mapping[str, Any]) -> bool:
    """Whether ``trial`` is a simulated one whose telemetry a re-run can give."""
    return trial.get("opponent_kind") in SIMULATED_OPPONENTS and trial.get("settings") is not None


class Recomputer:
    """Re-runs simulated trials, keeping the last settings' drivers built (thread-safe)."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._key: str | None = None
        self._workshop: Workshop | None = None

    def recompute(self, trial: Mapping[str, Any]) -> Recomputed:
        """Re-run the stored simulated ``trial`` (its settings, seed, controller and opponent)."""
        if not can_recompute(trial):
            raise ValueError(
                f"trial {trial.get('id')} is not a simulated trial; its telemetry cannot be re-run"
            )
        settings_dict = trial["settings"]
        key = json.dumps(settings_dict, sort_keys=True)
        out = Recomputed()
        with self._lock:
            if key != self._key or self._workshop is None:
                self._workshop = Workshop(Settings.from_dict(settings_dict))
                self._key = key
            workshop = self._workshop
            race = Trial(
                workshop.settings,
                ego=workshop.ego(trial["controller"]),
                opponent=workshop.opponent(parse_opponent(trial["opponent_kind"])),
                seed=int(trial["seed"]),
            )

            def record(step: StepRecord) -> None:
                out.ticks.append(tick_row(step))
                if step.ego_action.decision is not None:
                    out.decisions.append(decision_row(step.ego_action.decision))

            result = race.run(on_step=record)
        out.outcome, out.time_s, out.final_gap = result.outcome, result.time_s, result.final_gap
        stored_gap = trial.get("final_gap")
        out.reproduced = (
            result.outcome == trial.get("outcome")
            and stored_gap is not None
            and math.isclose(result.time_s, float(trial.get("time_s") or -1.0), abs_tol=1e-6)
            and abs(result.final_gap - float(stored_gap)) <= GAP_TOLERANCE_M
        )
        return out

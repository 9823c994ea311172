"""What the dashboard's Live cards show: each session as it is now, not as it last was.

While a trial runs a card shows its time, gap, belief and the robots where they are. Between
trials it shows the next trial (n of N, practice or not) with the robots at that trial's start,
and the last trial's outcome; the tick lateness is labelled as the current or the last trial's
and flagged against its target.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from app.race.trial import initial_states
from app.server.loadbench import TARGET_MAX_MS, TARGET_P99_MS
from app.server.page_health import page_health

RACING_PHASES = frozenset({"countdown", "running"})
"""Phases in which a participant is racing (a study started now slows their ticks)."""

LATENESS_TARGET_MS = {"p99": TARGET_P99_MS, "max": TARGET_MAX_MS}
"""Tick lateness targets [ms]."""


def lateness_summary(lateness_s: list[float], *, current: bool) -> dict[str, Any]:
    """p99 and max [ms] of the ticks' lateness [s], whether they miss the targets, and of which trial."""
    if not lateness_s:
        return {"ticks": 0, "p99_ms": None, "max_ms": None, "over": [], "of": None}
    values = np.asarray(lateness_s) * 1e3
    p99, worst = float(np.percentile(values, 99)), float(values.max())
    over = [name for name, value in (("p99", p99), ("max", worst)) if value > LATENESS_TARGET_MS[name]]
    return {
        "ticks": len(values),
        "p99_ms": p99,
        "max_ms": worst,
        "over": over,
        "of": "current" if current else "last",
    }


def _robot(state: Any) -> dict[str, float]:
    return {"x": state.x, "y": state.y, "theta": state.theta, "v": state.v}


def _last_trial(store: Any, participant_id: str) -> dict[str, Any] | None:
    """The participant's most recent trial that ended (finished or aborted), briefly."""
    ended = [t for t in store.list_trials(participant_id=participant_id) if t["status"] != "running"]
    if not ended:
        return None
    t = ended[-1]
    return {
        "id": t["id"],
        "plan_index": t.get("plan_index"),
        "practice": bool(t.get("practice")),
        "controller": t["controller"],
        "status": t["status"],
        "outcome": t.get("outcome"),
        "abort_reason": t.get("abort_reason"),
        "time_s": t.get("time_s"),
        "final_gap": t.get("final_gap"),
        "finished_at": t.get("finished_at"),
    }


def session_card(session: Any, store: Any, viz: Any = None) -> dict[str, Any]:
    """One Live card's data: the race now, or the next trial and the last outcome between trials,
    and the participant page's health (``page_health``)."""
    racing = session.phase == "running" or (session.phase == "finished" and session.trial is not None)
    items = session.plan["trials"]
    card: dict[str, Any] = {
        "participant_id": session.participant_id,
        "phase": session.phase,
        "paused": session.paused,
        "trials": len(items),
        "input_stale": None,
        "lateness": lateness_summary(list(session.lateness), current=session.phase == "running"),
        "last": _last_trial(store, session.participant_id),
        "page": page_health(session, viz),
        "watchable": viz is not None,
    }
    if racing:
        state = session.state()
        item = session.item
        card["now"] = {
            "trial": session.position + 1,
            "practice": bool(item["practice"]) if item else False,
            "t": state.t,
            "gap": state.gap,
            "belief": state.belief,
            "potential": state.potential,
            "outcome": session.outcome,
            "ego": state.ego.model_dump(),
            "opponent": state.opponent.model_dump(),
        }
        card["input_stale"] = state.input_stale if session.phase == "running" else None
        card["next"] = None
    else:
        item = session.item
        card["now"] = None
        if item is None:
            card["next"] = None
        else:
            ego, opponent = initial_states(session.settings, int(item["seed"]))
            card["next"] = {
                "trial": session.position + 1,
                "practice": bool(item["practice"]),
                "countdown_s": session.countdown_left if session.phase == "countdown" else None,
                "ego": _robot(ego),
                "opponent": _robot(opponent),
            }
    return _finite(card)


def _finite(value: Any) -> Any:
    """JSON-safe: NaN and infinities become None."""
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {k: _finite(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_finite(v) for v in value]
    return value


def racing_sessions(sessions: dict[str, Any]) -> list[str]:
    """Ids of the participants in a countdown or a race now."""
    return [pid for pid, s in sessions.items() if s.phase in RACING_PHASES]

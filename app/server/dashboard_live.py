"""What the dashboard's Live cards show: each session as it is now, not as it last was.

While a trial runs a card shows its time, gap, belief and the robots where they are. Between
trials it shows the next trial (n of N, practice or not) with the robots at that trial's start,
and the last trial's outcome; the tick lateness is labelled as the current or the last trial's
and flagged against its target.
"""

from __future__ import annotations

import math
from typing import Any

from app.live.lateness import TARGET_MAX_MS, TARGET_P99_MS, lateness_percentiles
from app.server.page_health import page_health

RACING_PHASES = frozenset({"countdown", "running"})
"""Phases in which a participant is racing (a study started now slows their ticks)."""

LATENESS_TARGET_MS = {"p99": TARGET_P99_MS, "max": TARGET_MAX_MS}
"""Tick lateness targets [ms]."""


def lateness_summary(lateness_s: list[float], *, current: bool) -> dict[str, Any]:
    """p99 and max [ms] of the ticks' lateness [s], whether they miss the targets, and of which trial."""
    if not lateness_s:
        return {"ticks": 0, "p99_ms": None, "max_ms": None, "over": [], "of": None}
    percentiles = lateness_percentiles(lateness_s)
    p99, worst = percentiles["p99"] * 1e3, percentiles["max"] * 1e3
    over = [name for name, value in (("p99", p99), ("max", worst)) if value > LATENESS_TARGET_MS[name]]
    return {
        "ticks": len(lateness_s),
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
        "input_health": t.get("input_health"),
        "time_s": t.get("time_s"),
        "final_gap": t.get("final_gap"),
        "finished_at": t.get("finished_at"),
    }


DISAGREE_HZ = 10.0
"""Input rate under which the server counts a page that says it samples as not reaching it [1/s]."""


def input_health_now(session: Any, page: dict[str, Any]) -> dict[str, Any]:
    """The input as the server gets it during a countdown or race: stale now, stale ticks of this
    trial so far and their share against the limit, messages received in the last second, and
    ``disagree``: the page reports sampling its device while the server gets (next to) nothing."""
    live = session.phase in RACING_PHASES
    ticks = len(session.lateness) if session.phase == "running" else 0
    stale_now = bool(session.latch.current()[1]) if live else None
    received = session.received_hz()
    sampling = bool(page.get("reporting")) and float(page.get("input_hz") or 0.0) >= DISAGREE_HZ
    limit = session.options.rules.max_stale_share
    share = session.stale_ticks / ticks if ticks else 0.0
    return {
        "stale_now": stale_now,
        "stale_ticks": session.stale_ticks if ticks else 0,
        "ticks": ticks,
        "stale_share": share,
        "max_stale_share": limit,
        "over": share > limit,
        "received_hz": received,
        "disagree": bool(
            live and sampling and session.wheel is None and (stale_now or received < DISAGREE_HZ)
        ),
        "connection": session.active_connection,
    }


def store_status(store: Any, min_free_bytes: int) -> dict[str, Any]:
    """The database as a start needs it: its fault (None when it takes writes), free space
    [bytes] against the minimum a start needs [bytes], and telemetry rows dropped so far [-]."""
    stats = store.writer_stats()
    free = store.free_bytes()
    return {
        "fault": stats.get("fault"),
        "fault_kind": stats.get("fault_kind"),
        "recovered_to": stats.get("recovered_to"),
        "free_bytes": free,
        "min_free_bytes": min_free_bytes,
        "low_space": free is not None and free < min_free_bytes,
        "dropped_rows": stats.get("dropped_rows", 0),
        "pending_rows": stats.get("pending_rows", 0),
    }


def session_card(session: Any, store: Any, viz: Any = None) -> dict[str, Any]:
    """One Live card's data: the race now, or the next trial and the last outcome between trials,
    the participant page's health (``page_health``), and the shared race it is in (its id, or None)."""
    racing = session.phase == "running" or (session.phase == "finished" and session.trial is not None)
    items = session.plan["trials"]
    card: dict[str, Any] = {
        "participant_id": session.participant_id,
        "phase": session.phase,
        "screen": session.screen.key if session.phase == "instructions" and session.screen else None,
        "paused": session.paused,
        "trials": len(items),
        "input_stale": None,
        "lateness": lateness_summary(list(session.lateness), current=session.phase == "running"),
        "last": _last_trial(store, session.participant_id),
        "page": page_health(session, viz),
        "watchable": viz is not None,
        "shared_race": session.shared.id if session.shared is not None else None,
    }
    card["input"] = input_health_now(session, card["page"])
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
            "others": _other_chasers(state),
            "rivals": _rivals(session.last_decision, state),
        }
        card["input_stale"] = state.input_stale if session.phase == "running" else None
        card["next"] = None
    else:
        item = session.item
        card["now"] = None
        if item is None:
            card["next"] = None
        else:
            coming = session.state()  # the robots at the coming race's start, every chaser's too
            card["next"] = {
                "trial": session.position + 1,
                "practice": bool(item["practice"]),
                "countdown_s": session.countdown_left if session.phase == "countdown" else None,
                "ego": _robot(coming.ego),
                "opponent": _robot(coming.opponent),
                "others": _other_chasers(coming),
            }
    return _finite(card)


def _other_chasers(state: Any) -> list[dict[str, Any]]:
    """The chasers besides the participant's in a race against several: chaser number (from 1),
    kind, x, y [m], theta [rad]; empty in a two-robot race."""
    return [
        {"chaser": i + 1, "kind": c.kind, "x": c.x, "y": c.y, "theta": c.theta}
        for i, c in enumerate(state.chasers)
        if i != state.own_chaser
    ]


def _rivals(decision: Any, state: Any) -> list[dict[str, Any]]:
    """The ego's model of each chaser at its last decision (race against several): chaser number,
    kind, belief P(level 0, 1, 2) [-], P_c [-], k*, and whether it is the most threatening."""
    parts = getattr(decision, "rivals", ()) if decision is not None else ()
    if not parts or len(parts) != len(state.chasers):
        return []
    return [
        {
            "chaser": i + 1,
            "kind": state.chasers[i].kind,
            "belief": part.belief.tolist(),
            "potential": part.potential,
            "estimated_level": part.estimated_level,
            "threat": i == decision.threat,
        }
        for i, part in enumerate(parts)
    ]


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


def live_answer(state: Any, study: dict[str, Any] | None) -> dict[str, Any]:
    """What the Live tab shows: every live session's card (the race now, or the next trial and
    the last outcome), who is racing, the running simulated study (``study``) and the database."""
    sessions = state.sessions.sessions
    return {
        "sessions": [session_card(s, state.store, state.viz) for s in list(sessions.values())],
        "racing": racing_sessions(sessions),
        "study": study,
        "lateness_target_ms": LATENESS_TARGET_MS,
        "store": store_status(state.store, state.sessions.options.min_free_bytes),
    }

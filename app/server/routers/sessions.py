"""Live sessions: ``/api/sessions`` (each one's summary, an observer's view pairing, pause / resume / abort)."""

from __future__ import annotations

from fastapi import APIRouter, HTTPException
from pydantic import BaseModel, Field

from app.live.lateness import lateness_percentiles
from app.server.deps import (
    Experimenter,
    State,
    pair_view,
    participant_or_404,
)
from app.server.page_health import page_health

router = APIRouter(prefix="/api/sessions", tags=["sessions"])


@router.get("")
def list_sessions(state: State, _: Experimenter) -> list[dict]:
    """Every live session: phase, time, gap, belief, P_c, input health, tick lateness and the
    participant page's health (its frame rate, input rate, focus, 3D view)."""
    return [_session_summary(s, state.viz) for s in state.sessions.sessions.values()]


class ObserverPairing(BaseModel):
    """How to open an experimenter's Viser client on a participant's race."""

    path: str = Field(description="websocket path for the Viser client: /view/ws/<pairing id>, one use")
    url_path: str = Field(description="the client's page on this server; {ws} stands for ws(s)://host:port")
    expires_s: float = Field(description="the pairing id is gone unless a client uses it within this [s]")


@router.post("/{participant_id}/observe")
def observe_session(participant_id: str, state: State, _: Experimenter) -> ObserverPairing:
    """A pairing for an observer: a Viser client showing the race with every layer (409 without Viser)."""
    if state.viz is None:
        raise HTTPException(409, "this server runs without the live 3D view (--no-viser)")
    participant_or_404(state, participant_id)
    path = f"/view/ws/{pair_view(state, participant_id, role='observer')}"
    return ObserverPairing(
        path=path,
        url_path=f"/viser-client/?websocket={{ws}}{path}",
        expires_s=state.viz.pairings.observer_ttl_s,
    )


@router.post("/{participant_id}/{action}")
def control_session(participant_id: str, action: str, state: State, _: Experimenter) -> dict:
    """Pause, resume or abort a participant's running trial."""
    session = state.sessions.sessions.get(participant_id)
    if session is None:
        raise HTTPException(404, f"no live session of {participant_id!r}")
    if action in ("pause", "resume") and session.shared is not None:
        raise HTTPException(
            409,
            f"{participant_id} is in shared race {session.shared.id}, which cannot be paused: "
            f"stop it with DELETE /api/races/{session.shared.id}",
        )
    if action == "pause":
        session.paused = True
    elif action == "resume":
        session.paused = False
    elif action == "abort":
        session.abort("aborted by the experimenter")
    else:
        raise HTTPException(404, f"unknown action {action!r}; use pause, resume or abort")
    return _session_summary(session, state.viz)


def _session_summary(session, viz=None) -> dict:
    state = session.state()
    lateness = lateness_percentiles(session.lateness)
    return {
        "participant_id": session.participant_id,
        "phase": session.phase,
        "paused": session.paused,
        "t": state.t,
        "gap": state.gap,
        "belief": state.belief,
        "potential": state.potential,
        "trial": state.trial,
        "trials": state.trials,
        "input_stale": state.input_stale,
        "lateness_p99_ms": lateness["p99"] * 1e3,
        "lateness_max_ms": lateness["max"] * 1e3,
        "ego": state.ego.model_dump(),
        "opponent": state.opponent.model_dump(),
        "page": page_health(session, viz),
    }

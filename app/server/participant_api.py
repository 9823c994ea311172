"""What the participant page asks of the server with the participant's own token (thin routers)."""

from __future__ import annotations

import dataclasses

from fastapi import APIRouter, HTTPException
from pydantic import BaseModel, ConfigDict, Field

from app.server.calibration import Calibration
from app.server.consent import consent_given, consent_refusal
from app.server.deps import WRITE_WAIT_S, Participant, State
from app.storage.store import utc_now

router = APIRouter(prefix="/api/me", tags=["participant"])

CONSENT_VERSION_PATTERN = r"^[A-Za-z0-9_.-]{1,40}$"


class ConsentAnswer(BaseModel):
    """The participant's answer to the consent form, and which version of the form they read."""

    model_config = ConfigDict(extra="forbid", strict=True)

    agree: bool
    form: str = Field(pattern=CONSENT_VERSION_PATTERN, description="version of the consent text shown")


class Setup(BaseModel):
    """Where the participant stands: consent, calibration, plan progress, and whether a 3D view runs."""

    id: str
    status: str
    consent: dict | None
    calibration: dict | None
    position: int = Field(description="plan items done [-]")
    trials: int = Field(description="plan items in all [-]")
    practice: int = Field(description="practice trials at the start of the plan [-]")
    live_view: bool
    track: dict = Field(description="lateral range y_min, y_max and robot_size of the track [m]")


class ViewPairing(BaseModel):
    """How to open the participant's own Viser client: its port and websocket path."""

    viser_port: int
    path: str = Field(description="websocket path for the Viser client: /pair/<pairing id>")
    expires_s: float = Field(description="the pairing id stays valid this long unless used [s]")


@router.get("/setup")
def setup(participant: Participant, state: State) -> Setup:
    """The participant's consent, calibration and progress, so the page can resume where they were."""
    plan = participant.get("plan") or {}
    return Setup(
        id=participant["id"],
        status=participant.get("status") or "new",
        consent=participant.get("consent"),
        calibration=participant.get("calibration"),
        position=int(participant.get("plan_position") or 0),
        trials=len(plan.get("trials") or []),
        practice=int(plan.get("practice_count") or 0),
        live_view=state.viz is not None,
        track=dataclasses.asdict(state.sessions.settings.track),
    )


@router.post("/consent")
def consent(answer: ConsentAnswer, participant: Participant, state: State) -> dict:
    """Record consent (status 'active') or its refusal (status 'declined', and nothing else stored)."""
    given = consent_given(participant)
    if given is not None:
        if given == answer.agree:
            return {"consent": participant["consent"], "status": participant["status"]}
        if given:
            raise HTTPException(409, "consent was already given; to withdraw, tell the experimenter")
        raise HTTPException(409, "you declined to take part; the experimenter can reset this")
    record = {"given": answer.agree, "form": answer.form, "at": utc_now()}
    status = "active" if answer.agree else "declined"
    state.store.update_participant(participant["id"], consent=record, status=status, wait_s=WRITE_WAIT_S)
    return {"consent": record, "status": status}


@router.put("/calibration")
def calibration(body: Calibration, participant: Participant, state: State) -> dict:
    """Store the participant's device calibration (replacing any earlier one)."""
    _require_consent(participant)
    record = {**body.model_dump(), "saved_at": utc_now()}
    state.store.update_participant(participant["id"], calibration=record, wait_s=WRITE_WAIT_S)
    return record


@router.post("/view")
def view(participant: Participant, state: State) -> ViewPairing:
    """A fresh pairing for the participant's Viser client (409 when the server runs without Viser)."""
    _require_consent(participant)
    if state.viz is None:
        raise HTTPException(409, "this server runs without the live 3D view (--no-viser)")
    pairing = state.viz.pair(participant["id"])
    return ViewPairing(viser_port=state.viz.port, path=f"/pair/{pairing}", expires_s=state.viz.pairings.ttl_s)


def _require_consent(participant: dict) -> None:
    refusal = consent_refusal(participant)
    if refusal is not None:
        raise HTTPException(
            409, f"{refusal} (POST /api/me/consent)" if consent_given(participant) is None else refusal
        )

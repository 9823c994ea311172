"""What the participant page asks of the server with the participant's own token (thin routers)."""

from __future__ import annotations

import dataclasses
from typing import Annotated

from fastapi import APIRouter, HTTPException, Query
from fastapi.responses import HTMLResponse
from pydantic import BaseModel, ConfigDict, Field

from app.server.access import consent_given, consent_refusal
from app.server.calibration import Calibration
from app.server.consent_copy import CopyRefused, consent_copy
from app.server.deps import WRITE_WAIT_S, Participant, State, pair_view
from app.storage.store import utc_now

router = APIRouter(prefix="/api/me", tags=["participant"])

SHA256_PATTERN = r"^[0-9a-f]{64}$"


class ConsentAnswer(BaseModel):
    """The participant's answer to the consent text, and which text (its hash) they read."""

    model_config = ConfigDict(extra="forbid", strict=True)

    agree: bool
    text_sha256: str = Field(pattern=SHA256_PATTERN, description="SHA-256 of the consent text shown (hex)")


class ConsentForm(BaseModel):
    """The consent text the server runs with (``racelab serve --consent FILE`` or the template)."""

    name: str = Field(description="file name of the text")
    format: str = Field(description="'markdown' or 'html': the file's format")
    text_sha256: str = Field(description="SHA-256 of the file's exact bytes (hex): send it with the answer")
    html: str = Field(description="the text rendered and sanitised: safe to insert into the page")
    text: str = Field(description="the file's text, exactly as hashed")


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
    view_host: str | None = Field(
        None, description="host name to load the view from (another site than the page's), if configured"
    )
    expires_s: float = Field(description="the pairing id stays valid this long unless used [s]")


class PageSession(BaseModel):
    """A credential for this page (``sessionStorage``), so the join link's token can leave the
    address bar and the browser's history; it authenticates as the token does."""

    credential: str


@router.post("/session")
def page_session(participant: Participant, state: State) -> PageSession:
    """Trade the join link's token (or an earlier credential) for a new page session credential."""
    return PageSession(credential=state.store.open_page_session(participant["id"], wait_s=WRITE_WAIT_S))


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


@router.get("/consent")
def consent_form(participant: Participant, state: State) -> ConsentForm:
    """The consent text to show, with the hash an answer must carry."""
    text = state.consent
    return ConsentForm(
        name=text.name, format=text.format, text_sha256=text.sha256, html=text.html, text=text.text
    )


@router.get("/consent/copy", response_class=HTMLResponse)
def consent_copy_page(participant: Participant, state: State) -> HTMLResponse:
    """The participant's printable copy of the consent they gave: the exact text, its SHA-256,
    the time and their id (409 before they agreed, or when the server now runs another text)."""
    try:
        page = consent_copy(state.consent, participant.get("consent"), participant["id"])
    except CopyRefused as refused:
        raise HTTPException(409, str(refused)) from None
    return HTMLResponse(page, headers={"Cache-Control": "no-store"})


@router.post("/consent")
def consent(answer: ConsentAnswer, participant: Participant, state: State) -> dict:
    """Record consent (status 'active') or its refusal (status 'declined', and nothing else stored).

    409 when the answer names another text than the current one (the page must show it again).
    """
    current = state.consent
    if answer.text_sha256 != current.sha256:
        raise HTTPException(
            409,
            f"the answer is for another consent text (sha256 {answer.text_sha256[:12]}...) than the "
            f"server's ({current.name}, sha256 {current.sha256[:12]}...): reload the page and read it again",
        )
    given = consent_given(participant)
    if given is not None:
        if given == answer.agree:
            return {"consent": participant["consent"], "status": participant["status"]}
        if given:
            raise HTTPException(409, "consent was already given; to withdraw, tell the experimenter")
        raise HTTPException(409, "you declined to take part; the experimenter can reset this")
    record = {"given": answer.agree, "form": current.name, "text_sha256": current.sha256, "at": utc_now()}
    earlier = participant.get("consent")
    if isinstance(earlier, dict) and earlier.get("history"):  # consenting again after a reset
        record["history"] = earlier["history"]
    status = "active" if answer.agree else "declined"
    state.store.update_participant(participant["id"], consent=record, status=status, wait_s=WRITE_WAIT_S)
    return {"consent": record, "status": status}


@router.put("/calibration")
def calibration(
    body: Calibration,
    participant: Participant,
    state: State,
    replaces: Annotated[str | None, Query(max_length=64)] = None,
) -> dict:
    """Store the participant's device calibration. A saved one is replaced only when ``replaces``
    names it (its ``saved_at``, which the page saw): a device chosen in another tab or window
    never silently replaces a calibration (409, the page reloads it). The same calibration again
    changes nothing."""
    _require_consent(participant)
    saved = participant.get("calibration")
    if isinstance(saved, dict):
        if {k: v for k, v in saved.items() if k != "saved_at"} == body.model_dump():
            return saved
        if replaces != saved.get("saved_at"):
            device = saved.get("gamepad_id") or saved.get("device")
            raise HTTPException(
                409,
                f"a calibration ({device}, saved {saved.get('saved_at')}) is stored that this page did not "
                "show: reload the page to see it before replacing it",
            )
    record = {**body.model_dump(), "saved_at": utc_now()}
    state.store.update_participant(participant["id"], calibration=record, wait_s=WRITE_WAIT_S)
    return record


@router.post("/view")
def view(participant: Participant, state: State) -> ViewPairing:
    """A fresh pairing for the participant's Viser client (409 when the server runs without Viser)."""
    _require_consent(participant)
    if state.viz is None:
        raise HTTPException(409, "this server runs without the live 3D view (--no-viser)")
    pairing = pair_view(state, participant["id"])
    return ViewPairing(
        viser_port=state.viz.port,
        path=f"/pair/{pairing}",
        expires_s=state.viz.pairing_ttl_s,
        view_host=state.config.view_host,
    )


def _require_consent(participant: dict) -> None:
    refusal = consent_refusal(participant)
    if refusal is not None:
        raise HTTPException(
            409, f"{refusal} (POST /api/me/consent)" if consent_given(participant) is None else refusal
        )

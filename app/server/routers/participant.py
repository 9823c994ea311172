"""What the participant page asks of the server with the participant's own token (thin routers)."""

from __future__ import annotations

import dataclasses
from typing import Annotated

from anyio import from_thread
from fastapi import APIRouter, HTTPException, Query
from fastapi import Path as FastApiPath
from fastapi.responses import HTMLResponse
from pydantic import BaseModel, ConfigDict, Field

from app.live.instructions import Screen, due_screen
from app.server.access import consent_given, consent_refusal
from app.server.calibration import Calibration
from app.server.consent_copy import CopyRefused, consent_copy
from app.server.deps import WRITE_WAIT_S, Participant, State, pair_view
from app.server.routers.questionnaire import plan_position
from app.storage.store import utc_now
from app.study.plans import blocks_of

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
    practice_total: int = Field(0, description="practice trials in the whole plan [-]")
    instructions: str | None = Field(
        None, description="the instruction screen due now ('start', 'block-N', 'end'), else null"
    )
    live_view: bool
    track: dict = Field(description="lateral range y_min, y_max and robot_size of the track [m]")
    questionnaire_due: bool = Field(False, description="a questionnaire is due (GET /api/me/questionnaire)")
    keyboard: dict = Field(
        description="the keyboard's ramp times steer_s, centre_s, pedal_s, pedal_release_s [s]"
    )


class ViewPairing(BaseModel):
    """How to open the participant's own Viser client: its page and websocket path on this server."""

    client_path: str = Field(default="/viser-client/", description="the Viser client's page on this server")
    path: str = Field(description="websocket path for the Viser client: /view/ws/<pairing id>")
    view_host: str | None = Field(
        None, description="host name to load the view from (another site than the page's), if configured"
    )
    expires_s: float = Field(description="the pairing id stays valid this long unless used [s]")


class PageSession(BaseModel):
    """A credential for this page (``sessionStorage``), so the join link's token can leave the
    address bar and the browser's history; it authenticates as the token does."""

    credential: str


@router.get("")
def me(participant: Participant, state: State) -> dict:
    """The participant's own status: plan position, phase, and the Viser port."""
    session = state.sessions.sessions.get(participant["id"])
    return {
        "id": participant["id"],
        "status": participant.get("status"),
        "position": participant.get("plan_position") or 0,
        "trials": len(participant["plan"]["trials"]),
        "phase": session.phase if session else None,
        "viser_port": state.viser_port,
    }


@router.post("/session")
def page_session(participant: Participant, state: State) -> PageSession:
    """Trade the join link's token (or an earlier credential) for a new page session credential."""
    return PageSession(credential=state.store.open_page_session(participant["id"], wait_s=WRITE_WAIT_S))


@router.get("/setup")
def setup(participant: Participant, state: State) -> Setup:
    """The participant's consent, calibration and progress, so the page can resume where they were."""
    plan = participant.get("plan") or {}
    position = plan_position(state, participant)
    gate = state.questionnaires
    items = plan.get("trials") or []
    leading = next((i for i, item in enumerate(items) if not item["practice"]), len(items))
    screen = _due_screen(participant, state)
    return Setup(
        id=participant["id"],
        status=participant.get("status") or "new",
        consent=participant.get("consent"),
        calibration=participant.get("calibration"),
        position=position,
        trials=len(items),
        practice=leading,
        practice_total=sum(1 for item in items if item["practice"]),
        instructions=screen.key if screen else None,
        live_view=state.viz is not None,
        track=dataclasses.asdict(state.sessions.settings.track),
        questionnaire_due=gate is not None and gate.due(participant["id"], plan, position) is not None,
        keyboard=dataclasses.asdict(state.sessions.settings.keyboard),
    )


class InstructionScreen(BaseModel):
    """The instruction screen due now (``app.live.instructions``), or none (``screen`` null)."""

    screen: str | None = Field(
        description="'start', 'block-N' (before block N, 0-based), 'end'; null: none due"
    )
    kind: str | None = Field(default=None, description="'start', 'block' or 'end'")
    block: int | None = Field(default=None, description="the block it opens (0-based), for kind 'block'")
    blocks: int = Field(default=0, description="blocks in the plan [-]")
    html: str = Field(
        default="", description="the protocol's Markdown with its placeholders filled in, sanitised"
    )


def _due_screen(participant: dict, state) -> Screen | None:
    plan = participant.get("plan") or {}
    protocol = state.protocols.get(plan.get("protocol_version")) if state.protocols is not None else None
    if protocol is None:
        return None
    continued = {v["screen"] for v in state.store.instruction_views(participant["id"]) if v["continued_at"]}
    session = state.sessions.sessions.get(participant["id"])  # its position is ahead of the stored one
    position = session.position if session is not None else int(participant.get("plan_position") or 0)
    return due_screen(plan, protocol, position, continued)


@router.get("/instructions")
def instructions(participant: Participant, state: State) -> InstructionScreen:
    """The instruction screen due now (its first showing is stored), or ``screen`` null."""
    screen = _due_screen(participant, state)
    if screen is None or consent_given(participant) is not True:
        return InstructionScreen(screen=None)
    state.store.instruction_shown(participant["id"], screen.key, participant["plan"].get("protocol_version"))
    return InstructionScreen(
        screen=screen.key,
        kind=screen.kind,
        block=screen.block,
        blocks=len(blocks_of(participant["plan"]["trials"])),
        html=screen.html,
    )


@router.post("/instructions/{screen}/continue")
def continue_instructions(
    screen: Annotated[str, FastApiPath(pattern=r"^(start|end|block-[0-9]{1,4})$")],
    participant: Participant,
    state: State,
) -> InstructionScreen:
    """The participant pressed Continue on ``screen``: stored; the next screen due (or none).

    409 when ``screen`` is not the one due (a stale page: it shows the due one again)."""
    _require_consent(participant)
    due = _due_screen(participant, state)
    if due is None or due.key != screen:
        raise HTTPException(
            409, f"the screen {screen!r} is not the one due now ({due.key if due else 'none'})"
        )
    version = participant["plan"].get("protocol_version")
    state.store.instruction_shown(participant["id"], screen, version, continued=True).result(WRITE_WAIT_S)
    session = state.sessions.sessions.get(participant["id"])
    if session is not None:
        from_thread.run(session.instructions_continued)
    return instructions(state.store.get_participant(participant["id"]) or participant, state)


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
        path=f"/view/ws/{pairing}",
        expires_s=state.viz.pairing_ttl_s,
        view_host=state.config.view_host,
    )


def _require_consent(participant: dict) -> None:
    refusal = consent_refusal(participant)
    if refusal is not None:
        raise HTTPException(
            409, f"{refusal} (POST /api/me/consent)" if consent_given(participant) is None else refusal
        )

"""The experimenter's participants: ``/api/participants`` (create with a plan, list, read, change,
reset consent, a new join link, delete, erase their data)."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Literal, Self

from anyio import from_thread
from fastapi import APIRouter, HTTPException, Query
from pydantic import BaseModel, Field

from app.race.players import CONTROLLERS, EGO_CONTROLLERS, HUMAN, ControllerName, parse_live_race
from app.server.access import ERASED_REASON, WITHDRAWN_REASON, consent_given, status_change_refusal
from app.server.bodies import ID_PATTERN, StrictBody
from app.server.deps import (
    WRITE_WAIT_S,
    Experimenter,
    State,
    participant_or_404,
    public_participant,
)
from app.server.state import AppState
from app.storage.store import utc_now
from app.study.plans import make_plan, with_race

router = APIRouter(prefix="/api/participants", tags=["participants"])


class NewParticipant(StrictBody):
    """A participant to create: id, plan sizes, notes, and where their input comes from."""

    id: str = Field(pattern=ID_PATTERN)
    practice: int = Field(2, ge=0, le=20)
    trials_per_controller: int = Field(20, ge=1, le=200)
    seed: int | None = Field(None, ge=0, le=2**31 - 1)
    notes: str = Field("", max_length=2000)
    input_source: str = Field("browser", pattern=r"^(browser|pygame(:[A-Za-z0-9_.-]{1,64})?)$")
    controllers: list[ControllerName] = Field(
        list(CONTROLLERS),
        min_length=1,
        max_length=len(EGO_CONTROLLERS),
        description="ego controllers of the plan (default: the paper's two)",
    )
    order: Literal["alternating", "blocked"] = Field(
        "alternating", description="alternating: the controllers take turns; blocked: a block of each"
    )
    blocks_per_controller: int = Field(1, ge=1, le=50, description="blocked: blocks of each controller")
    counterbalancing: Literal["rotation", "williams"] = Field(
        "rotation",
        description="rotation (the cyclic order) or williams (carry-over balanced) across participants",
    )
    pilot: bool = Field(
        False, strict=True, description="a pilot: out of the results unless pilots are asked for"
    )
    race: str = Field(
        HUMAN,
        max_length=100,
        description="the chasers of every race of the plan in start order, joined by '+': 'human' (the "
        "participant alone) or with simulated chasers, e.g. 'human+level1' (at most 3)",
    )


PLAN_FIELDS = (
    "practice",
    "trials_per_controller",
    "controllers",
    "order",
    "blocks_per_controller",
    "counterbalancing",
)
"""The body's fields a protocol file decides instead."""


class ParticipantUpdate(StrictBody):
    """Fields the experimenter may change."""

    notes: str | None = Field(None, max_length=2000)
    pilot: bool | None = Field(None, strict=True)
    status: str | None = Field(None, pattern="^(invited|active|done|withdrawn)$")


class JoinLink(BaseModel):
    """A participant's token (shown once) and the join link that carries it."""

    id: str
    token: str
    join_url: str

    @classmethod
    def for_token(cls, participant_id: str, token: str, **more) -> Self:
        """The answer for ``token``, with the page's link ``/join?token=...``."""
        return cls(id=participant_id, token=token, join_url=f"/join?token={token}", **more)


class CreatedParticipant(JoinLink):
    """The new participant, their token (shown once), join link and plan."""

    plan: dict


@router.post("", status_code=201)
def create_participant(body: NewParticipant, state: State, _: Experimenter) -> CreatedParticipant:
    """Create a participant with a counterbalanced plan; returns the join link with their token."""
    if body.id == "sim":
        raise HTTPException(422, "the id 'sim' is reserved for simulated studies")
    if len(set(body.controllers)) != len(body.controllers):
        raise HTTPException(422, "each controller may appear only once")
    decided = sorted(set(PLAN_FIELDS) & body.model_fields_set)
    if state.protocol is not None and decided:
        version = state.protocol_version
        assert version is not None  # stored at start with the protocol
        raise HTTPException(
            422,
            f"the server runs protocol {version['name']!r} (version {version['version']}): its plans follow "
            f"it, so leave out {', '.join(decided)}",
        )
    if body.order == "alternating" and body.blocks_per_controller != 1:
        raise HTTPException(422, "blocks_per_controller: only a blocked order has blocks of a controller")
    if body.trials_per_controller % body.blocks_per_controller:
        raise HTTPException(
            422,
            f"trials_per_controller ({body.trials_per_controller}) must split into "
            f"blocks_per_controller ({body.blocks_per_controller}) equal blocks",
        )
    _check_race(body.race, state)
    if state.store.get_participant(body.id) is not None:
        raise HTTPException(409, f"participant {body.id!r} exists")
    _check_profile(body.input_source, state.config.devices)

    def plan(number: int) -> dict:  # in the writer's transaction: numbers never repeat
        seed = body.seed if body.seed is not None else number
        if state.protocol is not None:
            return with_race(state.protocol_plan(number, seed), body.race)
        return with_race(
            make_plan(
                number,
                practice=body.practice,
                trials_per_controller=body.trials_per_controller,
                seed=seed,
                controllers=tuple(body.controllers),
                order=body.order,
                blocks_per_controller=body.blocks_per_controller,
                counterbalancing=body.counterbalancing,
            ),
            body.race,
        )

    try:
        token = state.store.create_participant(
            body.id,
            plan=plan,
            notes=body.notes,
            input_source=body.input_source,
            pilot=body.pilot,
            wait_s=WRITE_WAIT_S,
        )
    except ValueError as error:  # created by a concurrent request since the check above
        raise HTTPException(409, str(error)) from None
    return CreatedParticipant.for_token(body.id, token, plan=state.store.get_plan(body.id))


def _check_race(race: str, state: AppState) -> None:
    """422 naming the problem of a race this server cannot run (``parse_live_race``; a race of
    several chasers moves the participant's robot by whole steps)."""
    try:
        chasers = parse_live_race(race)
    except ValueError as error:
        raise HTTPException(422, str(error)) from None
    substeps = state.sessions.settings.trial.human_substeps
    if len(chasers) > 1 and substeps != 1:
        raise HTTPException(
            422,
            f"race {race!r}: a race of several chasers moves the participant's robot once a step, and "
            f"this server runs trial.human_substeps = {substeps}",
        )


def _check_profile(input_source: str, devices: Path) -> None:
    """422 unless a 'pygame:NAME' source names a device profile the server has."""
    if ":" not in input_source:
        return
    from app.inputs.profiles import load_profiles

    name = input_source.split(":", 1)[1]
    try:
        profiles = load_profiles(Path(devices))
    except ValueError as error:
        raise HTTPException(422, f"the server's device profiles cannot be read: {error}") from None
    if name not in profiles:
        known = ", ".join(sorted(profiles)) or "none"
        raise HTTPException(422, f"unknown device profile {name!r}; the server has: {known}")


@router.get("")
def list_participants(state: State, _: Experimenter) -> list[dict]:
    """Every participant with status and plan position (no tokens)."""
    return [public_participant(p) for p in state.store.list_participants()]


@router.get("/{participant_id}")
def get_participant(participant_id: str, state: State, _: Experimenter) -> dict:
    """One participant, with their plan and trials."""
    participant = participant_or_404(state, participant_id)
    return {
        **public_participant(participant),
        "trials": state.store.list_trials(participant_id=participant_id),
    }


@router.patch("/{participant_id}")
def update_participant(participant_id: str, body: ParticipantUpdate, state: State, _: Experimenter) -> dict:
    """Change notes or status. A withdrawal (and a refusal of consent) is final: 409 for any other
    status then; only the participant's new consent (after ``/consent/reset``) brings them back."""
    participant = participant_or_404(state, participant_id)
    fields = body.model_dump(exclude_none=True)
    refusal = status_change_refusal(participant, fields.get("status"))
    if refusal is not None:
        raise HTTPException(409, refusal)
    if fields:
        state.store.update_participant(participant_id, wait_s=WRITE_WAIT_S, **fields)
    if fields.get("status") == "withdrawn":  # nothing more is recorded: close their sockets
        from_thread.run(state.sessions.disconnect, participant_id, WITHDRAWN_REASON)
    return public_participant(participant_or_404(state, participant_id))


@router.post("/{participant_id}/consent/reset")
def reset_consent(participant_id: str, state: State, _: Experimenter) -> dict:
    """Show a withdrawn or declined participant the consent form again (status 'invited'): they
    race again only once they consent anew (a new consent record with its text's hash); the old
    records stay in the consent's ``history``."""
    participant = participant_or_404(state, participant_id)
    status = participant.get("status")
    if status not in ("withdrawn", "declined") and consent_given(participant) is not False:
        raise HTTPException(
            409, f"only a withdrawn or declined participant's consent is reset (this one is {status})"
        )
    consent = participant.get("consent")
    record = consent if isinstance(consent, dict) else {}
    ended = {k: v for k, v in record.items() if k != "history"}
    history = [*record.get("history", []), {**ended, "ended": status, "reset_at": utc_now()}]
    state.store.update_participant(
        participant_id, consent={"history": history}, status="invited", wait_s=WRITE_WAIT_S
    )
    return public_participant(participant_or_404(state, participant_id))


@router.post("/{participant_id}/link")
def new_join_link(participant_id: str, state: State, _: Experimenter) -> JoinLink:
    """A new join link for a participant who lost theirs; the old link stops working."""
    participant_or_404(state, participant_id)
    if participant_id == "sim":
        raise HTTPException(422, "the simulated participant 'sim' cannot join")
    token = state.store.reset_participant_token(participant_id, wait_s=WRITE_WAIT_S)
    from_thread.run(
        state.sessions.disconnect,
        participant_id,
        "this join link was replaced by a new one: ask the experimenter",
    )
    return JoinLink.for_token(participant_id, token)


@router.delete("/{participant_id}")
def delete_participant(
    participant_id: str,
    state: State,
    _: Experimenter,
    confirm: Annotated[str | None, Query(max_length=64)] = None,
) -> dict:
    """Delete a participant and all their data; ``?confirm=ID`` must repeat the id."""
    participant_or_404(state, participant_id)
    if confirm != participant_id:
        raise HTTPException(400, "confirm the deletion with ?confirm=<the participant's id>")
    from_thread.run(
        lambda: state.sessions.disconnect(
            participant_id, "the experimenter removed you from the study", forget=True
        )
    )
    state.store.delete_participant(participant_id, wait_s=WRITE_WAIT_S)  # deleted before we answer
    return {"deleted": participant_id}


@router.delete("/{participant_id}/data")
def erase_participant_data(
    participant_id: str,
    state: State,
    _: Experimenter,
    confirm: Annotated[str | None, Query(max_length=64)] = None,
) -> dict:
    """Erase a participant's data (trials, ticks, decisions, inputs, page sessions, notes, consent,
    calibration) from the database file, keeping a tombstone: their id, number and plan with
    status 'deleted', so numbering and counts stay honest. ``?confirm=ID`` must repeat the id.
    Answers the rows deleted per table once the file holds none of it (WAL truncated)."""
    participant = participant_or_404(state, participant_id)
    if participant_id == "sim":
        raise HTTPException(422, "the simulated participant 'sim' has no personal data; delete its studies")
    if confirm != participant_id:
        raise HTTPException(400, "confirm the deletion with ?confirm=<the participant's id>")
    if participant.get("status") == "deleted":
        raise HTTPException(409, f"participant {participant_id!r}'s data was deleted already")
    from_thread.run(lambda: state.sessions.disconnect(participant_id, ERASED_REASON, forget=True))
    deleted = state.store.erase_participant_data(participant_id, wait_s=WRITE_WAIT_S).result()
    return {"erased": participant_id, "status": "deleted", "deleted_rows": deleted}

"""The questionnaire the participant owes now, and their answers, item by item (``app.live.questionnaires``)."""

from __future__ import annotations

import asyncio

from fastapi import APIRouter, HTTPException
from pydantic import Field, StrictFloat, StrictInt, StrictStr

from app.live.questionnaires import AnswerRefused, page_view
from app.server.access import consent_refusal
from app.server.bodies import StrictBody
from app.server.deps import WRITE_WAIT_S, Participant, State
from app.storage.store import AlreadyAnswered

router = APIRouter(prefix="/api/me", tags=["participant"])

MAX_DURATION_S = 86_400.0
"""Longest time an item may have taken [s]."""


class Answer(StrictBody):
    """One item's answer: which questionnaire (and definition) the page showed, after which plan
    item, the item, its value (a number for likert / slider, the option or text, null to skip an
    optional item) and the time from the item shown to answered."""

    questionnaire_id: str = Field(max_length=40)
    questionnaire_sha256: str = Field(pattern=r"^[0-9a-f]{64}$")
    after_index: int = Field(ge=0, le=100_000)
    item_id: str = Field(max_length=40)
    value: StrictInt | StrictFloat | StrictStr | None = Field(union_mode="left_to_right")
    duration_s: float = Field(ge=0, le=MAX_DURATION_S, description="from the item shown to answered [s]")


def plan_position(state, participant: dict) -> int:
    """Plan items the participant has done: their live session's count (its write to the database
    may still be queued), else the stored one."""
    session = state.sessions.sessions.get(participant["id"])
    return session.position if session is not None else int(participant.get("plan_position") or 0)


def _gate(state):
    gate = state.questionnaires
    if gate is None:
        raise HTTPException(409, "this server asks no questionnaires")
    return gate


@router.get("/questionnaire")
async def questionnaire(participant: Participant, state: State) -> dict:
    """The questionnaire due now (its items, those answered and the next one), or {"due": null}."""
    gate = state.questionnaires
    if gate is None:
        return {"due": None}
    due = await asyncio.to_thread(
        gate.due, participant["id"], participant["plan"] or {}, plan_position(state, participant)
    )
    session = state.sessions.sessions.get(participant["id"])
    if due is None and session is not None:  # a session held while the answers could not be read
        await session.questionnaire_answered()
    return {"due": page_view(due) if due is not None else None}


@router.post("/answers")
async def answer(body: Answer, participant: Participant, state: State) -> dict:
    """Store one answer; 409 when it is not the questionnaire due now or the item is answered,
    422 for an unknown item, a value the item does not take, or a time longer than the server saw."""
    refusal = consent_refusal(participant)
    if refusal is not None:
        raise HTTPException(409, refusal)
    gate = _gate(state)
    pid, plan = participant["id"], participant["plan"] or {}
    try:
        stored = await asyncio.to_thread(
            gate.record, pid, plan, plan_position(state, participant), body, WRITE_WAIT_S
        )
    except AnswerRefused as refused:
        raise HTTPException(refused.status, str(refused)) from None
    except AlreadyAnswered as error:
        raise HTTPException(409, str(error)) from None
    session = state.sessions.sessions.get(pid)
    due = await asyncio.to_thread(gate.due, pid, plan, plan_position(state, participant))
    if session is not None:
        await session.questionnaire_answered()
    elif due is None and plan_position(state, participant) >= len(plan.get("trials") or []):
        # the end questionnaire answered from a page without a live session (a restarted server)
        await asyncio.to_thread(state.store.update_participant, pid, status="done", wait_s=WRITE_WAIT_S)
    return {"stored": stored["id"], "due": page_view(due) if due is not None else None}

"""Shared races of several participants: ``/api/races`` (make one, list them, cancel one)."""

from __future__ import annotations

from fastapi import APIRouter, HTTPException
from pydantic import Field

from app.race.players import MAX_CHASERS, ControllerName
from app.server.access import consent_refusal
from app.server.bodies import StrictBody
from app.server.deps import Experimenter, State, participant_or_404

router = APIRouter(prefix="/api/races", tags=["races"])


class NewRace(StrictBody):
    """A shared race: its participants, who take the race's 'human' places in order."""

    participants: list[str] = Field(
        min_length=2,
        max_length=MAX_CHASERS,
        description="participant ids, in the order of the race's 'human' places",
    )
    race: str = Field(
        max_length=100,
        description="the chasers in start order joined by '+': 'human' once per participant, and simulated "
        "chasers (level0, level1, level2, random, greedy), e.g. 'human+human+level1' (at most 3)",
    )
    controller: ControllerName = Field("mixed", description="the ego's controller")
    seed: int = Field(0, ge=0, le=2**31 - 1, description="seed of the start layout")


@router.post("", status_code=201)
async def create_race(body: NewRace, state: State, _: Experimenter) -> dict:
    """Put the participants into one race: each one's page shows it; it starts when all press Start."""
    rows = [participant_or_404(state, pid) for pid in body.participants]
    for row in rows:
        refusal = consent_refusal(row)
        if refusal is not None:
            raise HTTPException(409, f"{row['id']} cannot race: {refusal}")
    try:
        shared = state.sessions.create_race(rows, body.race, controller=body.controller, seed=body.seed)
    except ValueError as error:
        raise HTTPException(422, str(error)) from None
    for member in shared.members:
        await member.broadcast()
    return shared.summary()


@router.get("")
def list_races(state: State, _: Experimenter) -> list[dict]:
    """The shared races not closed yet: members (chaser, ready, connected, dropped), phase, trial."""
    return [race.summary() for race in list(state.sessions.races.values())]


@router.delete("/{race_id}")
async def cancel_race(race_id: int, state: State, _: Experimenter) -> dict:
    """Call the race off: before its start nobody raced; a running race is stored aborted."""
    shared = state.sessions.races.get(race_id)
    if shared is None:
        raise HTTPException(404, f"no open shared race {race_id}")
    await shared.cancel("cancelled by the experimenter")
    return shared.summary()

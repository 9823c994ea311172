"""Request dependencies: the app's state and the two kinds of token."""

from __future__ import annotations

import re
from typing import Annotated

from fastapi import Depends, Header, HTTPException, Path, Query, Request

from app.server.bodies import ID_PATTERN
from app.server.state import AppState


def get_state(request: Request) -> AppState:
    """The server's shared state (store, sessions, settings)."""
    return request.app.state.racelab


State = Annotated[AppState, Depends(get_state)]


def _bearer(authorization: str | None) -> str | None:
    if authorization and authorization.lower().startswith("bearer "):
        return authorization[7:].strip()
    return None


def require_experimenter(state: State, authorization: Annotated[str | None, Header()] = None) -> None:
    """403 unless the request carries the experimenter token (Authorization: Bearer ...)."""
    token = _bearer(authorization)
    if token is None:
        raise HTTPException(401, "experimenter token required (Authorization: Bearer TOKEN)")
    if not state.store.check_experimenter_token(token):
        raise HTTPException(403, "not the experimenter token")


def require_participant(
    state: State,
    authorization: Annotated[str | None, Header()] = None,
    token: Annotated[str | None, Query(max_length=200)] = None,
) -> dict:
    """The participant whose token the request carries (header or ?token=); 403 otherwise."""
    presented = _bearer(authorization) or token
    if not presented:
        raise HTTPException(401, "participant token required")
    participant = state.store.participant_for_token(presented)
    if participant is None:
        raise HTTPException(403, "unknown participant token")
    return participant


Experimenter = Annotated[None, Depends(require_experimenter)]
Participant = Annotated[dict, Depends(require_participant)]

WRITE_WAIT_S = 3.0
"""How long an API write waits for the database's write lock before it answers 503 [s]."""

SQLITE_MAX_INT = 2**63 - 1
"""Largest integer SQLite stores; a larger id can name no row."""
RowId = Annotated[int, Path(ge=1, le=SQLITE_MAX_INT, description="a row id (1 .. 2^63 - 1)")]
"""A trial, study or job id in a path."""


def pair_view(state: AppState, participant_id: str, role: str = "participant") -> str:
    """A pairing id from the live view (``app.viz.view_process``); 503 with Retry-After when the
    view's process does not run or answer."""
    if state.viz is None:
        raise HTTPException(503, "the 3D view is off on this server (racelab serve --no-viser)")
    try:
        return state.viz.pair(participant_id, role)
    except RuntimeError as exc:  # ViewUnavailable
        raise HTTPException(503, str(exc), headers={"Retry-After": "5"}) from None


def participant_or_404(state: AppState, participant_id: str) -> dict:
    """The stored participant; 422 for an id that cannot be one, 404 for an unknown one."""
    if not re.match(ID_PATTERN, participant_id):
        raise HTTPException(422, "participant ids are 1-64 characters of A-Z a-z 0-9 _ -")
    participant = state.store.get_participant(participant_id)
    if participant is None:
        raise HTTPException(404, f"no participant {participant_id!r}")
    return participant


def public_participant(participant: dict) -> dict:
    """A participant's row without its token hash."""
    return {k: v for k, v in participant.items() if k != "token_hash"}

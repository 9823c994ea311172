"""The participant page: ``GET /join?token=...`` serves ``static/join.html`` to a known participant.

The page trades the token for a session credential and drops it from the address bar, so a
reload asks for ``/join`` alone: that serves the page too, which signs in with the credential it
kept (or says the link is incomplete)."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

from fastapi import APIRouter, Query
from fastapi.responses import FileResponse, PlainTextResponse, Response

from app.server.deps import State

router = APIRouter()

JOIN_PAGE = Path(__file__).resolve().parents[3] / "static" / "join.html"
"""The participant page (plain HTML; its scripts and styles come from /static)."""


@router.get("/join", include_in_schema=False)
def join(state: State, token: Annotated[str | None, Query(max_length=200)] = None) -> Response:
    """The participant page; 403 for a token no participant holds. Without a token (a reload after
    the page removed it) the page signs in with its session credential, or explains the link."""
    if token and state.store.participant_for_token(token) is None:
        return PlainTextResponse(
            "This join link is not valid (unknown participant token): ask the experimenter for a new one.",
            status_code=403,
        )
    return FileResponse(JOIN_PAGE, media_type="text/html", headers={"Cache-Control": "no-store"})

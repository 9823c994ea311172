"""The participant page: ``GET /join?token=...`` serves ``static/join.html`` to a known participant."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

from fastapi import APIRouter, Query
from fastapi.responses import FileResponse, PlainTextResponse, Response

from app.server.deps import State

router = APIRouter()

JOIN_PAGE = Path(__file__).resolve().parents[2] / "static" / "join.html"
"""The participant page (plain HTML; its scripts and styles come from /static)."""


@router.get("/join", include_in_schema=False)
def join(state: State, token: Annotated[str | None, Query(max_length=200)] = None) -> Response:
    """The participant page; 400 without a token, 403 for a token no participant holds."""
    if not token:
        return PlainTextResponse(
            "This join link has no token: open the full link the experimenter gave you (/join?token=...).",
            status_code=400,
        )
    if state.store.participant_for_token(token) is None:
        return PlainTextResponse(
            "This join link is not valid (unknown participant token): ask the experimenter for a new one.",
            status_code=403,
        )
    return FileResponse(JOIN_PAGE, media_type="text/html", headers={"Cache-Control": "no-store"})

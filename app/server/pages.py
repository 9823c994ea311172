"""The HTML pages: the participant's join page and the experimenter's dashboard."""

from __future__ import annotations

from pathlib import Path

from fastapi import APIRouter
from fastapi.responses import FileResponse, RedirectResponse

router = APIRouter(include_in_schema=False)
STATIC = Path(__file__).resolve().parents[2] / "static"


@router.get("/")
def index() -> RedirectResponse:
    """The dashboard is the landing page of the experimenter."""
    return RedirectResponse("/dashboard")


@router.get("/join")
def join() -> FileResponse:
    """The participant's page; its ?token= links it to their session."""
    return FileResponse(STATIC / "participant.html")


@router.get("/dashboard")
def dashboard() -> FileResponse:
    """The experimenter's dashboard."""
    return FileResponse(STATIC / "dashboard.html")

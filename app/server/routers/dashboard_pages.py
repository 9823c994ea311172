"""The dashboard's page: ``/dashboard`` (static/dashboard.html; it asks for the experimenter token)."""

from __future__ import annotations

from pathlib import Path

from fastapi import APIRouter
from fastapi.responses import FileResponse

router = APIRouter(prefix="/dashboard")

STATIC = Path(__file__).resolve().parents[3] / "static"
"""The project's static pages."""


@router.get("", include_in_schema=False)
def dashboard() -> FileResponse:
    """The experimenter's dashboard (it asks for the experimenter token)."""
    return FileResponse(STATIC / "dashboard.html", media_type="text/html; charset=utf-8")

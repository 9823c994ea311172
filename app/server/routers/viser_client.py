"""Viser's web client for replays: ``/viser-client/`` serves the client build that ships with viser;
opened with ``?playbackPath=<url of a .viser file>`` it plays that recording with a timeline."""

from __future__ import annotations

from pathlib import Path

from fastapi import APIRouter, HTTPException
from fastapi.responses import FileResponse, RedirectResponse

router = APIRouter(prefix="/viser-client")


def viser_client_index() -> Path:
    """index.html of the viser client build installed with the viser package."""
    import viser

    return Path(viser.__file__).resolve().parent / "client" / "build" / "index.html"


@router.get("", include_in_schema=False)
def viser_client_redirect() -> RedirectResponse:
    """Viser's client lives under /viser-client/."""
    return RedirectResponse("/viser-client/")


@router.get("/", include_in_schema=False)
def viser_client() -> FileResponse:
    """Viser's own web client (one self-contained page)."""
    index = viser_client_index()
    if not index.is_file():
        raise HTTPException(503, f"the viser client build is missing ({index})")
    return FileResponse(index, media_type="text/html; charset=utf-8")

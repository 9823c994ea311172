"""The participant page: ``GET /join?token=...`` serves ``static/join.html`` to a known participant.

The page trades the token for a session credential and drops it from the address bar, so a
reload asks for ``/join`` alone: that serves the page too, which signs in with the credential it
kept (or says the link is incomplete). A link whose token no participant holds (mistyped, cut
short, or retired by a new link) gets a page in the participant page's style that says what to do.
"""

from __future__ import annotations

import re
from html import escape
from pathlib import Path

from fastapi import APIRouter
from fastapi.responses import FileResponse, HTMLResponse, Response

from app.server.deps import State

router = APIRouter()

JOIN_PAGE = Path(__file__).resolve().parents[3] / "static" / "join.html"
"""The participant page (plain HTML; its scripts and styles come from /static)."""

TOKEN_SHAPE = re.compile(r"[A-Za-z0-9_-]{1,200}")
"""What a join token can look like (URL-safe base64); anything else is a damaged link."""


@router.get("/join", include_in_schema=False)
def join(state: State, token: str | None = None) -> Response:
    """The participant page; 403 and a page that explains for a token no participant holds, 400 for
    one that cannot be a token. Without a token (a reload after the page removed it) the page signs
    in with its session credential, or explains the link."""
    if token is not None and token != "":
        if not TOKEN_SHAPE.fullmatch(token):
            return bad_link_page(
                "This join link is damaged",
                "Part of the link is missing or was changed (it may have been cut off when it was copied).",
                400,
            )
        if state.store.participant_for_token(token) is None:
            return bad_link_page(
                "This join link is not valid",
                "It is not a link of this study any more: the experimenter may have made you a new one, "
                "or it was mistyped.",
                403,
            )
    return FileResponse(JOIN_PAGE, media_type="text/html", headers={"Cache-Control": "no-store"})


def bad_link_page(title: str, why: str, status: int) -> HTMLResponse:
    """A page in the participant page's style: what is wrong with the link, and what to do."""
    page = f"""<!doctype html>
<html lang="en">
<head>
  <meta charset="utf-8">
  <meta name="viewport" content="width=device-width, initial-scale=1">
  <title>RaceLab: {escape(title)}</title>
  <link rel="icon" href="data:,">
  <link rel="stylesheet" href="/static/css/join.css">
</head>
<body data-screen="bad-link">
  <section id="screen-bad-link" class="screen card">
    <h1>{escape(title)}</h1>
    <p>{escape(why)}</p>
    <p><strong>What to do:</strong> ask the experimenter for your join link again and open it
      exactly as you get it. Nothing has been recorded from this link.</p>
  </section>
</body>
</html>
"""
    return HTMLResponse(page, status_code=status, headers={"Cache-Control": "no-store"})

"""The participant page: ``GET /join?token=...`` serves ``static/join.html`` to a known participant;
``GET /join/STUDY_CODE?pid=ID`` is the protocol's self-registration link.

The page trades the token for a session credential and drops it from the address bar, so a
reload asks for ``/join`` alone: that serves the page too, which signs in with the credential it
kept (or says the link is incomplete). A link whose token no participant holds (mistyped, cut
short, or retired by a new link) gets a page in the participant page's style that says what to do."""

from __future__ import annotations

import html
import re
from pathlib import Path
from typing import Annotated

from fastapi import APIRouter, Query
from fastapi import Path as FastApiPath
from fastapi.responses import FileResponse, HTMLResponse, RedirectResponse, Response

from app.server.bodies import ID_PATTERN
from app.server.deps import WRITE_WAIT_S, State
from app.storage.store import RegistrationFull, RegistrationRefused

router = APIRouter(prefix="/join")

JOIN_PAGE = Path(__file__).resolve().parents[3] / "static" / "join.html"
"""The participant page (plain HTML; its scripts and styles come from /static)."""


TOKEN_SHAPE = re.compile(r"[A-Za-z0-9_-]{1,200}")
"""What a join token can look like (URL-safe base64); anything else is a damaged link."""


@router.get("", include_in_schema=False)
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
  <title>RaceLab: {html.escape(title)}</title>
  <link rel="icon" href="data:,">
  <link rel="stylesheet" href="/static/css/join.css">
</head>
<body data-screen="bad-link">
  <section id="screen-bad-link" class="screen card">
    <h1>{html.escape(title)}</h1>
    <p>{html.escape(why)}</p>
    <p><strong>What to do:</strong> ask the experimenter for your join link again and open it
      exactly as you get it. Nothing has been recorded from this link.</p>
  </section>
</body>
</html>
"""
    return HTMLResponse(page, status_code=status, headers={"Cache-Control": "no-store"})


@router.get("/{study_code}", include_in_schema=False)
def self_register(
    study_code: Annotated[str, FastApiPath(max_length=64)],
    state: State,
    pid: Annotated[str | None, Query(max_length=200)] = None,
) -> Response:
    """A self-registration link (``/join/STUDY_CODE?pid=ID``, from a recruitment site's URL): the
    first visit makes participant ID with a plan of the server's protocol, a later one resumes
    them; either way the page opens signed in, with no token to type. Off unless the protocol
    enables it; capped; visits are rate limited (``registration.RegistrationBudget``: 60 a minute, 30 at once)."""
    registration = state.protocol.self_registration if state.protocol is not None else None
    if registration is None or not registration.enabled or study_code != registration.study_code:
        return notice_page(
            "No such study", "This study link is not open. Check the link, or ask the experimenter.", 404
        )
    if pid is None or not re.fullmatch(ID_PATTERN, pid) or pid == "sim":
        return notice_page(
            "This link is incomplete",
            "The link needs your participant id (?pid=...: 1 to 64 letters, digits, - or _). "
            "Open the full link from the recruitment site.",
            400,
        )
    if not state.registrations.take():
        return notice_page(
            "Please wait a moment", "Many people are joining right now: reload this page in a minute.", 429
        )

    def plan(number: int) -> dict:
        return state.protocol_plan(number, number)

    try:
        credential, _ = state.store.register_participant(
            pid, study_code=study_code, cap=registration.cap, plan=plan, wait_s=WRITE_WAIT_S
        )
    except RegistrationFull:
        return notice_page(
            "This study is full",
            "Thank you for your interest: every place in this study is taken, so you cannot take part. "
            "Nothing about you has been stored.",
            403,
        )
    except RegistrationRefused:
        return notice_page(
            "This id cannot join by this link",
            "A participant with this id was registered another way. Ask the experimenter for your own join link.",
            409,
        )
    # the page trades the credential for its own and removes it from the address bar, as a join link's token
    return RedirectResponse(
        f"/join?token={credential}", status_code=303, headers={"Cache-Control": "no-store"}
    )


def notice_page(title: str, text: str, status: int) -> HTMLResponse:
    """A plain page that says one thing (in the participant page's style)."""
    body = (
        '<!doctype html><html lang="en"><head><meta charset="utf-8">'
        '<meta name="viewport" content="width=device-width, initial-scale=1">'
        f'<title>RaceLab: {html.escape(title)}</title><link rel="icon" href="data:,">'
        '<link rel="stylesheet" href="/static/css/join.css"></head><body>'
        f'<section class="screen card" id="notice"><h1>{html.escape(title)}</h1><p>{html.escape(text)}</p></section>'
        "</body></html>"
    )
    return HTMLResponse(body, status_code=status, headers={"Cache-Control": "no-store"})

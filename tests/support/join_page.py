"""Driving the participant page in a real browser: a fake gamepad, a participant, the database."""

from __future__ import annotations

import asyncio
import json
import sqlite3
import time
from collections.abc import Callable
from typing import Any

from app.inputs.fake_gamepad import FAKE_GAMEPAD, G29_CHROME_ID  # noqa: F401 (re-exported)

PAGE_TIMEOUT_MS = 90_000
"""Bound of Playwright's own waits on a page (a click waits for its element): software rendering
on a loaded machine can take long; a wait ends as soon as what it waits for is there."""


def create_participant(
    server, pid: str, *, practice: int, trials_per_controller: int, controllers: list[str] | None = None
) -> dict:
    """Create a participant over the experimenter API (``controllers``: the plan's, else the
    default two); returns the API's answer (token, join_url, plan)."""
    body: dict = {"id": pid, "practice": practice, "trials_per_controller": trials_per_controller}
    if controllers is not None:
        body["controllers"] = controllers
    with server.client() as http:
        response = http.post("/api/participants", json=body)
    assert response.status_code == 201, response.text
    return response.json()


def open_page(browser, url: str, *, fake_gamepad: bool = True, size: tuple[int, int] = (1280, 800)):
    """A new page of ``size`` pixels at ``url``; console and page errors are collected in ``page.errors``.

    Chromium renders the Viser view in software here (SwiftShader), so tests with Viser use a
    smaller window: the same GPU process draws the page's frames, and its input loop runs on them.
    """
    page = browser.new_page(viewport={"width": size[0], "height": size[1]})
    page.set_default_timeout(PAGE_TIMEOUT_MS)
    page.errors = []
    page.on("pageerror", lambda error: page.errors.append(f"pageerror: {error}"))
    page.on(
        "console", lambda message: message.type == "error" and page.errors.append(f"console: {message.text}")
    )
    if fake_gamepad:
        page.add_init_script(FAKE_GAMEPAD)
    page.goto(url)
    return page


def wait_for(
    predicate: Callable[[], Any],
    *,
    timeout: float = 60.0,
    interval: float = 0.02,
    what: str = "",
    page=None,
    message: Callable[[], Any] | None = None,
) -> Any:
    """Poll ``predicate`` until it returns something truthy; that value, or AssertionError after ``timeout`` [s].

    Pass ``page`` when the predicate reads what Playwright's events update (frames, routed
    sockets): the sync API delivers events only while it waits itself, not during ``time.sleep``.
    ``message``: what to add to the error (called once, on timeout), such as what the page shows.
    """
    deadline = time.monotonic() + timeout
    while True:
        value = predicate()
        if value:
            return value
        if time.monotonic() > deadline:
            seen = f": {message()!r}" if message is not None else ""
            raise AssertionError(f"timed out waiting for {what or predicate}{seen}")
        if page is not None:
            page.wait_for_timeout(interval * 1000)
        else:
            time.sleep(interval)


def page_state(page) -> dict | None:
    """The last state message the page received (``window.__racelab.state``)."""
    return page.evaluate("() => window.__racelab && window.__racelab.state")


def database(server) -> sqlite3.Connection:
    """The server's SQLite file, after flushing its writer; rows as ``sqlite3.Row``."""
    server.state.store.flush()
    db = sqlite3.connect(server.config.db)
    db.row_factory = sqlite3.Row
    return db


def participant_row(server, pid: str) -> dict:
    """The participant's row, JSON columns parsed."""
    row = dict(database(server).execute("select * from participants where id = ?", (pid,)).fetchone())
    for column in ("consent", "calibration"):
        row[column] = json.loads(row[column]) if row[column] is not None else None
    return row


def consent_answer(http, *, agree: bool = True, headers: dict | None = None) -> dict:
    """A consent answer for the server's current consent text (hash as ``GET /api/me/consent`` gives it)."""
    form = http.get("/api/me/consent", headers=headers)
    assert form.status_code == 200, form.text
    return {"agree": agree, "text_sha256": form.json()["text_sha256"]}


def agree(page) -> None:
    """Give consent on the consent screen and wait for the input check."""
    page.click("#consent-agree")
    page.wait_for_selector("#screen-check:not([hidden])")


def decline(page) -> None:
    """Decline on the consent screen, confirm it, and wait for the thank-you page."""
    page.click("#consent-decline")
    page.click("#consent-decline-yes")
    page.wait_for_selector("#screen-declined:not([hidden])")


def set_pad(page, *, axes: dict[int, float] | None = None, buttons: dict[int, float] | None = None) -> None:
    """Move the fake pad's axes / buttons (raw readings) and let the page see a few frames of it."""
    page.evaluate(
        "([a, b]) => window.__fakePad.set({axes: a, buttons: b})",
        [{str(k): v for k, v in (axes or {}).items()}, {str(k): v for k, v in (buttons or {}).items()}],
    )
    next_frames(page)


def next_frames(page, n: int = 3) -> None:
    """Wait until the page has drawn ``n`` more animation frames (so it has read the devices)."""
    page.evaluate(
        "(n) => new Promise((done) => { let k = 0; const f = () => (++k >= n ? done() : requestAnimationFrame(f)); requestAnimationFrame(f); })",
        n,
    )


def press_pad_button(page, index: int = 0) -> None:
    """Press and release a button of the fake pad."""
    set_pad(page, buttons={index: 1.0})
    set_pad(page, buttons={index: 0.0})


def session_of(server, pid: str):
    """The live session of a participant on the server (waits until the page has opened it)."""
    return wait_for(lambda: server.state.sessions.sessions.get(pid), what=f"a session of {pid}")


def wait_race_time(server, pid: str, t: float, *, timeout: float = 30.0) -> None:
    """Wait until the participant's running trial has reached race time ``t`` [s] (read on the server)."""

    def reached():
        session = server.state.sessions.sessions.get(pid)
        return (
            session is not None
            and session.phase == "running"
            and session.trial is not None
            and session.trial.time_s >= t
        )

    wait_for(reached, timeout=timeout, interval=0.005, what=f"race time {t} s of {pid}")


def wait_phase(page, phase: str, *, trial: int | None = None, timeout: float = 60.0) -> dict:
    """Wait until the page's last state message is in ``phase`` (and of plan item ``trial``)."""

    def reached():
        state = page_state(page)
        if state and state["phase"] == phase and (trial is None or state["trial"] == trial):
            return state
        return None

    return wait_for(reached, timeout=timeout, what=f"phase {phase} (trial {trial}) on the page")


def trials_of(server, pid: str) -> list[sqlite3.Row]:
    """The participant's stored trials, in order."""
    return (
        database(server)
        .execute("select * from trials where participant_id = ? order by id", (pid,))
        .fetchall()
    )


def ticks_of(server, trial_id: int) -> list[sqlite3.Row]:
    """A stored trial's ticks, in order."""
    return (
        database(server)
        .execute("select * from ticks where trial_id = ? order by step", (trial_id,))
        .fetchall()
    )


def drop_connections(server, pid: str) -> int:
    """Close the participant's sockets from the server's side, as a network drop would end them.

    Runs the close on the server's event loop (found through the session's running trial task),
    with 1001 ("going away"): 1012 is what uvicorn closes every socket with when the server stops,
    which the server stores as 'server stopped'.
    Returns how many sockets were closed.
    """
    session = server.state.sessions.sessions[pid]
    loop = session._task.get_loop()
    sockets = list(session.sockets)
    for socket in sockets:
        asyncio.run_coroutine_threadsafe(socket.close(code=1001, reason="connection dropped"), loop).result(5)
    return len(sockets)

"""The participant's WebSocket: state out every tick, validated input in (up to 60 Hz).

Only a participant who consented may connect (``access.consent_refusal``), with at most
``sessions.MAX_SOCKETS`` sockets at once: a further one is refused (the newest), with close code
4403 and a reason. The participant's sockets share one message budget (``MessageBudget``):
messages beyond it are dropped before they are parsed, with one error message per second, and the
socket is then read no faster than the budget refills (so a flood costs the event loop little
and other sessions' ticks are not held up: a backlog already received would otherwise be drained
without yielding). A ping is answered by a small pong. Socket closes the server decides carry code 4403 and a reason.
"""

from __future__ import annotations

import asyncio
import contextlib
import time

from fastapi import APIRouter, WebSocket, WebSocketDisconnect

from app.server.access import consent_refusal
from app.server.messages import (
    MAX_MESSAGES_PER_S,
    PONG,
    ErrorMessage,
    HealthMessage,
    InputMessage,
    MessageError,
    StartMessage,
    parse_client_message,
)
from app.server.sessions import CLOSE_REFUSED, MAX_SOCKETS

router = APIRouter()

ERROR_INTERVAL_S = 1.0
"""At most one 'too many messages' error per socket in this time [s]."""
YIELD_EVERY = 8
"""Messages handled between two yields to the event loop [-]."""


@router.websocket("/ws")
async def participant_socket(websocket: WebSocket, token: str = "") -> None:
    """One participant connection; ``?token=`` is the participant's token."""
    state = websocket.app.state.racelab
    participant = await asyncio.to_thread(state.store.participant_for_token, token) if token else None
    if participant is None:
        await websocket.close(code=CLOSE_REFUSED, reason="unknown participant token")
        return
    refusal = consent_refusal(participant)
    if refusal is not None:
        await websocket.close(code=CLOSE_REFUSED, reason=refusal)
        return
    session = state.sessions.session(participant)
    if len(session.sockets) >= MAX_SOCKETS:
        await websocket.accept()  # accepted, so the page is told why
        await websocket.close(
            code=CLOSE_REFUSED,
            reason=f"this link is already open {MAX_SOCKETS} times; close another tab or window",
        )
        return
    session.sockets.add(websocket)
    try:
        await websocket.accept()
        await websocket.send_text(session.state().model_dump_json())
        if session.wheel_error is not None:
            await _error(websocket, session.wheel_error)
        await _serve(websocket, state, session)
    except (WebSocketDisconnect, RuntimeError):
        pass
    finally:
        session.sockets.discard(websocket)
        if not session.sockets:
            session.abort("participant disconnected")
        with contextlib.suppress(Exception):
            await asyncio.sleep(0)


async def _serve(websocket: WebSocket, state, session) -> None:
    """Receive until the socket closes: budget, parse, act."""
    last_error, handled = -1e9, 0
    while True:
        handled += 1
        if handled % YIELD_EVERY == 0:  # a backlog is handed over without a pause: let others run
            await asyncio.sleep(0)
        message = await websocket.receive()
        if message["type"] == "websocket.disconnect":
            return
        received_unix_s = time.time()
        if not session.budget.take():
            now = time.monotonic()
            if now - last_error >= ERROR_INTERVAL_S:
                last_error = now
                await _error(
                    websocket,
                    f"more than {MAX_MESSAGES_PER_S} messages per second from this participant; dropping",
                )
            await asyncio.sleep(1.0 / MAX_MESSAGES_PER_S)  # read a flooding socket at the budget's pace
            continue
        text = message.get("text")
        if text is None:
            text = (message.get("bytes") or b"").decode("utf-8", "replace")
        try:
            parsed = parse_client_message(text)
        except MessageError as error:
            await _error(websocket, str(error))
            continue
        if isinstance(parsed, InputMessage):
            session.set_input(parsed, received_unix_s)
        elif isinstance(parsed, HealthMessage):
            session.set_health(parsed)
        elif isinstance(parsed, StartMessage):
            if not state.sessions.connect_wheel(session):
                await _error(websocket, f"cannot start: {session.wheel_error}")
            elif not session.request_start():
                await _error(websocket, f"cannot start now: the session is {session.phase}")
        else:
            await websocket.send_text(PONG)


async def _error(websocket: WebSocket, text: str) -> None:
    await websocket.send_text(ErrorMessage(message=text[:300]).model_dump_json())

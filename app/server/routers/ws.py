"""The participant's WebSocket: state out every tick, validated input in (up to 60 Hz).

Only a participant who consented may connect (``access.consent_refusal``). One page drives: a
new socket of the participant (a reload, another tab or window, another browser) takes over, and
the older ones are closed with code 4409 and a reason (the page stops sending and says so). Each
socket is a new connection with its own message numbering (``Session.open_connection``). Frames
larger than ``MAX_FRAME_BYTES`` are refused by the protocol layer (``UVICORN_OPTIONS``). The
participant's sockets share one budget of messages and bytes (``MessageBudget``):
messages beyond it are dropped before they are parsed, with one error message per second; a
socket that sends another ``FLOOD_CLOSE`` beyond the budget within that second is a flood, not a
page's backlog, and is closed (code 1008, with a reason), which also discards what it queued: the
protocol layer parses every frame a read brings before the app sees them, so a flood kept open
would hold up other sessions' ticks. The loop yields every ``YIELD_EVERY`` messages, since a
backlog that already arrived is otherwise handed over without a pause. A ping is answered by a
small pong. Socket closes the server decides carry code 4403 and a reason. A participant opens at
most ``OPENS_BURST`` sockets at once and then one per ``1 / OPENS_PER_S`` seconds (``OpenBudget``);
one more is refused in its handshake (HTTP 403: cheaper than a socket opened to be closed), before
it takes over; the page retries, as after a drop.
"""

from __future__ import annotations

import asyncio
import contextlib
import time

from fastapi import APIRouter, WebSocket, WebSocketDisconnect

from app.live.budget import OPENS_BURST, OPENS_PER_S
from app.live.manager import SERVER_STOPPED
from app.live.protocol import (
    MAX_MESSAGES_PER_S,
    PONG,
    ErrorMessage,
    HealthMessage,
    InputMessage,
    MessageError,
    StartMessage,
    parse_client_message,
)
from app.live.sessions import CLOSE_REFUSED, CLOSE_TAKEN_OVER, TAKEN_OVER_REASON
from app.server.access import consent_refusal
from app.storage.writer import StoreFault

router = APIRouter(prefix="/ws")

CLOSE_STORE_FAULT = 4503
"""Close code while the database cannot be read or written (the page reconnects, as after a drop)."""

CLOSE_SERVER_STOPPING = 1012
"""The code uvicorn closes every socket with when the server stops ("service restart")."""
CLOSE_TOO_MANY_OPENS = 4429
"""Close code of a handshake beyond the participant's ``OpenBudget``; the client sees HTTP 403."""
TOO_MANY_OPENS_REASON = (
    f"too many connections (more than {OPENS_BURST} at once, then one per {1 / OPENS_PER_S:g} s): retrying"
)

ERROR_INTERVAL_S = 1.0
"""At most one 'too many messages' error per socket in this time [s]."""
YIELD_EVERY = 8
"""Messages handled between two yields to the event loop [-]."""
FLOOD_CLOSE = MAX_MESSAGES_PER_S
"""Messages beyond the budget within one error interval after which the socket is closed [-]."""
CLOSE_FLOOD = 1008
"""Close code of a flooding socket (policy violation; the page shows the reason)."""
FLOOD_REASON = f"too many messages (more than {MAX_MESSAGES_PER_S} per second): connection closed"


@router.websocket("")
async def participant_socket(websocket: WebSocket, token: str = "") -> None:
    """One participant connection; ``?token=`` is the participant's token."""
    state = websocket.app.state.racelab
    try:
        participant = await asyncio.to_thread(state.store.participant_for_token, token) if token else None
    except StoreFault as fault:  # the database cannot be read: said, and the page retries later
        await websocket.accept()
        await websocket.close(code=CLOSE_STORE_FAULT, reason=f"the data cannot be stored: {fault}"[:120])
        return
    if participant is None:
        await websocket.close(code=CLOSE_REFUSED, reason="unknown participant token")
        return
    refusal = consent_refusal(participant)
    if refusal is not None:
        await websocket.close(code=CLOSE_REFUSED, reason=refusal)
        return
    session = state.sessions.session(participant)
    closed_with: int | None = None
    if not session.opens.take():  # refused in the handshake (HTTP 403), before any takeover
        await websocket.close(code=CLOSE_TOO_MANY_OPENS, reason=TOO_MANY_OPENS_REASON)
        return
    connection, taken_over = session.open_connection(websocket)
    try:
        await websocket.accept()
        for old in taken_over:  # the newest page drives; the others are told and stop
            session.sockets.discard(old)
            with contextlib.suppress(Exception):
                await asyncio.wait_for(old.close(code=CLOSE_TAKEN_OVER, reason=TAKEN_OVER_REASON), 1.0)
        await websocket.send_text(session.state().model_dump_json())
        if session.wheel_error is not None:
            await _error(websocket, session.wheel_error)
        closed_with = await _serve(websocket, state, session, connection)
    except (WebSocketDisconnect, RuntimeError):
        pass
    finally:
        session.sockets.discard(websocket)
        if not session.sockets:  # uvicorn closes every socket with 1012 when the server stops
            stopping = closed_with == CLOSE_SERVER_STOPPING
            session.connection_lost(
                SERVER_STOPPED if stopping else "participant disconnected", server_stopping=stopping
            )
        with contextlib.suppress(Exception):
            await asyncio.sleep(0)


async def _serve(websocket: WebSocket, state, session, connection: int) -> int | None:
    """Receive until the socket closes (or another page takes over): budget, parse, act. Returns
    the close code when the socket closed (None when it was taken over or closed by the server)."""
    last_error, handled, dropped = -1e9, 0, 0
    while True:
        handled += 1
        if handled % YIELD_EVERY == 0:  # a backlog is handed over without a pause: let others run
            await asyncio.sleep(0)
        message = await websocket.receive()
        if message["type"] == "websocket.disconnect":
            return message.get("code")
        if connection != session.active_connection:
            return None
        received_unix_s = time.time()
        text, data = message.get("text"), message.get("bytes")
        size = len(text.encode()) if text is not None else len(data or b"")
        if not session.budget.take(size=size):
            now = time.monotonic()
            if now - last_error >= ERROR_INTERVAL_S:
                last_error, dropped = now, 0
                await _error(
                    websocket,
                    f"more than {MAX_MESSAGES_PER_S} messages per second from this participant; dropping",
                )
            dropped += 1
            if dropped > FLOOD_CLOSE:  # a flood, not a backlog: its socket goes, and what it queued
                await websocket.close(code=CLOSE_FLOOD, reason=FLOOD_REASON)
                return None
            continue
        if text is None:
            text = (data or b"").decode("utf-8", "replace")
        try:
            parsed = parse_client_message(text)
        except MessageError as error:
            await _error(websocket, str(error))
            continue
        if isinstance(parsed, InputMessage):
            session.set_input(parsed, received_unix_s, connection)
        elif isinstance(parsed, HealthMessage):
            session.set_health(parsed)
        elif isinstance(parsed, StartMessage):
            refusal = session.start_refusal() if session.phase == "ready" else None
            if not state.sessions.connect_wheel(session):
                await _error(websocket, f"cannot start: {session.wheel_error}")
            elif refusal is not None:
                await _error(websocket, f"cannot start: {refusal}")
            elif not session.request_start():
                await _error(websocket, f"cannot start now: the session is {session.phase}")
        else:
            await websocket.send_text(PONG)


async def _error(websocket: WebSocket, text: str) -> None:
    await websocket.send_text(ErrorMessage(message=text[:300]).model_dump_json())

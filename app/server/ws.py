"""The participant's WebSocket: state out every tick, validated input in (up to 60 Hz)."""

from __future__ import annotations

import asyncio
import contextlib
import time

from fastapi import APIRouter, WebSocket, WebSocketDisconnect

from app.server.messages import (
    MAX_MESSAGES_PER_S,
    ErrorMessage,
    HealthMessage,
    InputMessage,
    MessageError,
    StartMessage,
    parse_client_message,
)

router = APIRouter()


@router.websocket("/ws")
async def participant_socket(websocket: WebSocket, token: str = "") -> None:
    """One participant connection; ``?token=`` is the participant's token."""
    state = websocket.app.state.racelab
    participant = state.store.participant_for_token(token) if token else None
    if participant is None:
        await websocket.close(code=4403, reason="unknown participant token")
        return
    if participant.get("status") == "declined":
        await websocket.close(code=4403, reason="the participant declined to take part")
        return
    await websocket.accept()
    session = state.sessions.session(participant)
    session.sockets.add(websocket)
    await websocket.send_text(session.state().model_dump_json())
    window_start, count = time.monotonic(), 0
    try:
        while True:
            message = await websocket.receive()
            if message["type"] == "websocket.disconnect":
                break
            text = message.get("text")
            if text is None:
                text = (message.get("bytes") or b"").decode("utf-8", "replace")
            now = time.monotonic()
            if now - window_start >= 1.0:
                window_start, count = now, 0
            count += 1
            if count > MAX_MESSAGES_PER_S:
                if count == MAX_MESSAGES_PER_S + 1:
                    await _error(websocket, f"more than {MAX_MESSAGES_PER_S} messages per second; dropping")
                continue
            try:
                parsed = parse_client_message(text)
            except MessageError as error:
                await _error(websocket, str(error))
                continue
            if isinstance(parsed, InputMessage):
                session.set_input(parsed)
            elif isinstance(parsed, HealthMessage):
                session.set_health(parsed)
            elif isinstance(parsed, StartMessage):
                if not session.request_start():
                    await _error(websocket, f"cannot start now: the session is {session.phase}")
            else:
                await websocket.send_text(session.state().model_dump_json())
    except (WebSocketDisconnect, RuntimeError):
        pass
    finally:
        session.sockets.discard(websocket)
        if not session.sockets:
            session.abort("participant disconnected")
        with contextlib.suppress(Exception):
            await asyncio.sleep(0)


async def _error(websocket: WebSocket, text: str) -> None:
    await websocket.send_text(ErrorMessage(message=text[:300]).model_dump_json())

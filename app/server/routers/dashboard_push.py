"""The dashboard's Live tab pushed over a WebSocket instead of polled: one socket per open tab.

The tab opens ``/api/dashboard/live/socket`` and sends ``{"token": "..."}`` first (a browser's
WebSocket takes no header; a token in the URL would reach logs). The server then sends the Live
answer (``dashboard_live.live_answer``, the same as ``GET /api/dashboard/live``) whenever it
changes, checked every ``PUSH_INTERVAL_S``, and at least every ``HEARTBEAT_S``, so a tab that
hears nothing for longer knows the server is gone even when no socket close reaches it. A stopping
server closes the socket (1012); the tab marks its cards stale and reconnects. One access log
line per tab, not one per poll.
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import time

from fastapi import APIRouter, WebSocket, WebSocketDisconnect
from fastapi.encoders import jsonable_encoder

from app.server.dashboard_live import live_answer
from app.server.dashboard_services import running_job

router = APIRouter(prefix="/api/dashboard")

PUSH_INTERVAL_S = 0.25
"""How often the server looks for a change of the Live answer [s]."""
HEARTBEAT_S = 2.0
"""Longest time between two messages, changed or not [s] (the tab calls the server gone after
``2.5 * HEARTBEAT_S`` of silence)."""
AUTH_TIMEOUT_S = 5.0
"""Time a new socket has to send its token [s]."""
CLOSE_NOT_EXPERIMENTER = 4403
"""Close code for a missing or wrong experimenter token (the tab asks for the token again)."""


@router.websocket("/live/socket")
async def live_socket(websocket: WebSocket) -> None:
    """Push the Live answer to one dashboard tab until it closes or the server stops."""
    app = websocket.app
    state = app.state.racelab
    await websocket.accept()
    try:
        first = await asyncio.wait_for(websocket.receive_text(), AUTH_TIMEOUT_S)
        token = json.loads(first).get("token") if first.startswith("{") else None
    except (TimeoutError, WebSocketDisconnect, ValueError, AttributeError):
        token = None
    if not isinstance(token, str) or not await asyncio.to_thread(state.store.check_experimenter_token, token):
        with contextlib.suppress(Exception):
            await websocket.close(code=CLOSE_NOT_EXPERIMENTER, reason="experimenter token required")
        return
    gone = asyncio.ensure_future(_until_closed(websocket))
    last_text, last_sent = "", 0.0
    try:
        while not gone.done():
            answer = await asyncio.to_thread(live_answer, state, running_job(app.state.dashboard))
            text = json.dumps(jsonable_encoder(answer), allow_nan=False)
            now = time.monotonic()
            if text != last_text or now - last_sent >= HEARTBEAT_S:
                await websocket.send_text(text)
                last_text, last_sent = text, now
            await asyncio.wait({gone}, timeout=PUSH_INTERVAL_S)
    except (WebSocketDisconnect, RuntimeError):
        pass
    finally:
        gone.cancel()


async def _until_closed(websocket: WebSocket) -> None:
    """Read (and ignore) what the tab sends until its socket closes."""
    with contextlib.suppress(WebSocketDisconnect, RuntimeError):
        while (await websocket.receive())["type"] != "websocket.disconnect":
            pass

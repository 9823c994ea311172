"""The 3D view's websocket on the server's own port: ``/view/ws/<pairing id>``, proxied to Viser.

Viser's websocket server takes no TLS and no credential, so its process listens on loopback only
(``app.viz.view_process.VIEW_HOST``) and a browser's Viser client reaches it through this route,
on the one port (and, with ``--tls-cert``, over wss):

- **Who**: the path's pairing id, issued to the participant page's credential (``POST
  /api/me/view``) or the experimenter's token (``POST /api/sessions/{id}/observe``), is claimed
  before anything reaches Viser (``app.viz.pairing``: an observer's once); a participant must still
  be one who may race (``access.consent_refusal``). Otherwise the handshake is refused (403).
- **Frames**: none larger than ``MAX_FRAME_BYTES`` is read (``main.UVICORN_OPTIONS``: close 1009
  from its header); a client's messages share a token bucket (``VIEW_MESSAGES_PER_S``): beyond it
  they are dropped, and a client that sends ``FLOOD_CLOSE`` more within a second is closed (1008).
- **What**: each browser message is decoded (msgpack, as Viser does) and passed on only when its
  ``type`` is one the role's view needs (``FORWARDED``): the camera reports, and an observer's panel
  toggles. Everything else (``ShareUrlRequest``, uploads, clicks) is dropped unread by Viser.
- Viser's messages to the browser pass unchanged, as they come.
"""

from __future__ import annotations

import asyncio
import contextlib
import itertools
import logging
import time
from collections import Counter

import msgspec
import websockets
from fastapi import APIRouter, WebSocket, WebSocketDisconnect
from websockets.asyncio.client import connect

from app.live.budget import MessageBudget
from app.live.protocol import MAX_FRAME_BYTES
from app.server.access import consent_refusal
from app.viz.pairing import PAIRING_ID

log = logging.getLogger(__name__)
router = APIRouter(prefix="/view/ws")

FORWARDED = {
    "participant": frozenset({"ViewerCameraMessage"}),
    "observer": frozenset({"ViewerCameraMessage", "GuiUpdateMessage"}),
}
"""The browser's message types passed on to Viser, per role (a participant's view has no panel)."""

VIEW_MESSAGES_PER_S = 120.0
"""A view's browser messages per second on average [1/s] (camera reports come at most once per
drawn frame, 60 Hz)."""
VIEW_BURST = 240.0
"""A view's browser messages at once [-]."""
VIEW_BYTES_PER_S = 64 * 1024
"""A view's browser bytes per second on average [bytes/s] (a camera report is ~200 bytes)."""
VIEW_BURST_BYTES = 256 * 1024
"""A view's browser bytes at once [bytes]."""
FLOOD_CLOSE = int(VIEW_MESSAGES_PER_S)
"""Messages beyond the budget within one second after which the view is closed [-]."""

CLOSE_REFUSED = 4403
"""Close code (a refused handshake: HTTP 403) of a missing, unknown or used pairing."""
CLOSE_VIEW_DOWN = 1013
"""Close code when the Viser process does not run or answer (try again later)."""
CLOSE_FLOOD = 1008
"""Close code of a view that floods the server."""
UPSTREAM_TIMEOUT_S = 5.0
"""How long the proxy waits for the Viser process to take a connection [s]."""

_connections = itertools.count(1)


def message_type(frame: bytes) -> str | None:
    """The ``type`` of one of Viser's client messages (a msgpack map), or None if it is not one."""
    try:
        decoded = msgspec.msgpack.decode(frame)
    except (msgspec.DecodeError, ValueError):
        return None
    kind = decoded.get("type") if isinstance(decoded, dict) else None
    return kind if isinstance(kind, str) else None


def forwarded(frame: bytes, role: str) -> bool:
    """Whether a browser message of a ``role`` view goes on to Viser."""
    return message_type(frame) in FORWARDED.get(role, frozenset())


@router.websocket("/{pairing_id}")
async def view_socket(websocket: WebSocket, pairing_id: str) -> None:
    """A browser's Viser client, paired by ``pairing_id``, proxied to the loopback Viser process."""
    state = websocket.app.state.racelab
    viz = state.viz
    if viz is None or not viz.alive:
        await websocket.close(code=CLOSE_VIEW_DOWN, reason="the 3D view is not running")
        return
    connection_id = next(_connections)
    pairing = viz.pairings.claim_pairing(pairing_id, connection_id) if PAIRING_ID.match(pairing_id) else None
    if pairing is None:
        await websocket.close(code=CLOSE_REFUSED, reason="unknown, expired or used pairing")
        return
    try:
        if pairing.role == "participant":
            participant = await asyncio.to_thread(state.store.get_participant, pairing.participant_id)
            refusal = "participant removed" if participant is None else consent_refusal(participant)
            if refusal is not None:
                await websocket.close(code=CLOSE_REFUSED, reason=refusal[:120])
                return
        protocols = [p for p in websocket.scope.get("subprotocols", []) if p.startswith("viser-v")][:1]
        try:
            upstream = await connect(
                viz.upstream_url(pairing.role, pairing.participant_id),
                subprotocols=protocols or None,  # type: ignore[arg-type]
                max_size=None,  # Viser's own scene messages, of any size
                compression=None,
                open_timeout=UPSTREAM_TIMEOUT_S,
            )
        except (OSError, TimeoutError, websockets.exceptions.WebSocketException) as error:
            log.warning("view proxy: the Viser process refused a connection (%s)", error)
            await websocket.close(code=CLOSE_VIEW_DOWN, reason="the 3D view is not answering")
            return
        await websocket.accept(subprotocol=protocols[0] if protocols else None)
        async with upstream:
            await _pump(websocket, upstream, pairing.role)
    finally:
        viz.pairings.release(connection_id)


async def _pump(websocket: WebSocket, upstream, role: str) -> None:
    """Both directions until either side closes; the other is then closed too."""
    down = asyncio.create_task(_to_browser(websocket, upstream))
    up = asyncio.create_task(_to_viser(websocket, upstream, role))
    try:
        await asyncio.wait({down, up}, return_when=asyncio.FIRST_COMPLETED)
    finally:
        for task in (down, up):
            task.cancel()
        await asyncio.gather(down, up, return_exceptions=True)
        with contextlib.suppress(Exception):
            await websocket.close()


async def _to_browser(websocket: WebSocket, upstream) -> None:
    with contextlib.suppress(websockets.exceptions.ConnectionClosed, WebSocketDisconnect, RuntimeError):
        async for frame in upstream:
            if isinstance(frame, bytes):
                await websocket.send_bytes(frame)
            else:
                await websocket.send_text(frame)


async def _to_viser(websocket: WebSocket, upstream, role: str) -> None:
    budget = MessageBudget(
        rate=VIEW_MESSAGES_PER_S,
        burst=VIEW_BURST,
        tokens=VIEW_BURST,
        byte_rate=VIEW_BYTES_PER_S,
        byte_burst=VIEW_BURST_BYTES,
        byte_tokens=VIEW_BURST_BYTES,
    )
    dropped: Counter[str] = Counter()
    over, over_since = 0, time.monotonic()
    try:
        while True:
            message = await websocket.receive()
            if message["type"] == "websocket.disconnect":
                return
            frame = message.get("bytes")
            if frame is None or len(frame) > MAX_FRAME_BYTES:
                dropped["text"] += 1
                continue
            now = time.monotonic()
            if not budget.take(now, len(frame)):
                if now - over_since > 1.0:
                    over, over_since = 0, now
                over += 1
                if over >= FLOOD_CLOSE:
                    await websocket.close(code=CLOSE_FLOOD, reason="too many messages: view closed")
                    return
                continue
            kind = message_type(frame)
            if kind not in FORWARDED[role]:
                dropped[kind or "undecodable"] += 1
                continue
            await upstream.send(frame)
    except (websockets.exceptions.ConnectionClosed, WebSocketDisconnect, RuntimeError):
        return
    finally:
        if dropped or budget.dropped:
            log.info(
                "view proxy: dropped from a %s view: %s; over the budget: %d",
                role,
                ", ".join(f"{kind} {n}" for kind, n in dropped.most_common()) or "none",
                budget.dropped,
            )

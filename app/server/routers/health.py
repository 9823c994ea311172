"""``/health``: whether the server is ready, and the Viser port it got."""

from __future__ import annotations

from fastapi import APIRouter

from app.server.deps import State

router = APIRouter(prefix="/health", tags=["health"])


@router.get("")
def health(state: State) -> dict:
    """'ok' once the server is ready; the Viser port it really got (None without Viser)."""
    return {"status": "ok", "viser_port": state.viser_port, "clock": state.config.clock}

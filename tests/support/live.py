"""A real uvicorn server on a free port, in a thread, with a simulated clock and a real SQLite file."""

from __future__ import annotations

import asyncio
import socket
import threading
import time
from pathlib import Path

import httpx
import uvicorn

from app.live.clock import SimulatedClock
from app.server.config import ServerSettings
from app.server.main import UVICORN_OPTIONS, create_app
from app.server.tls import uvicorn_tls_options


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class LockstepClock(SimulatedClock):
    """Simulated time in step with a test client: it moves to the next deadline only after the
    client has answered the last state it got (``answered()``, called from the client's thread),
    then yields ``pause_s`` of real time so the server reads that answer before its next tick.

    A loaded machine then slows the race down instead of letting the simulated clock outrun the
    client (whose inputs would go stale). ``patience_s`` of real time without an answer lets the
    clock move on anyway, so a client that stops answering cannot hang the server.
    """

    def __init__(self, pause_s: float = 0.002, patience_s: float = 10.0):
        super().__init__(pause_s)
        self.patience_s = patience_s
        self._answered = threading.Event()

    def answered(self) -> None:
        """The client has handled the latest state (and sent its input, if any)."""
        self._answered.set()

    async def sleep_until(self, deadline: float) -> None:
        give_up = time.monotonic() + self.patience_s
        while not self._answered.is_set() and time.monotonic() < give_up:
            await asyncio.sleep(0.0005)
        self._answered.clear()
        await super().sleep_until(deadline)


class LiveServer:
    """Handle of a running test server: base URLs, experimenter token, database path."""

    def __init__(self, config: ServerSettings):
        self.config = config
        self.app = create_app(config)
        self.server = uvicorn.Server(
            uvicorn.Config(
                self.app,
                host="127.0.0.1",
                port=config.port,
                log_level="warning",
                **UVICORN_OPTIONS,
                **uvicorn_tls_options(config.tls_cert, config.tls_key),
            )
        )
        self.thread = threading.Thread(target=self.server.run, daemon=True)

    def __enter__(self) -> LiveServer:
        self.thread.start()
        deadline = time.monotonic() + 30
        while not self.server.started:
            if time.monotonic() > deadline or not self.thread.is_alive():
                raise RuntimeError("test server did not start")
            time.sleep(0.02)
        self.state = self.app.state.racelab
        self.token = self.state.new_experimenter_token
        return self

    def __exit__(self, *exc) -> None:
        self.server.should_exit = True
        self.thread.join(timeout=20)

    @property
    def http(self) -> str:
        return f"http://127.0.0.1:{self.config.port}"

    @property
    def ws(self) -> str:
        return f"ws://127.0.0.1:{self.config.port}/ws"

    def use_lockstep_clocks(self) -> None:
        """Sessions created from now on run on a ``LockstepClock`` (see ``session_clock``) with the
        configured pause between ticks (10 ms: the client's answers stay below the socket's flood limit)."""
        pause_s = self.config.tick_pause_ms / 1000.0
        self.state.sessions.clock_factory = lambda: LockstepClock(pause_s)

    def session_clock(self, participant_id: str):
        """The clock of a participant's live session (it exists once the socket is open)."""
        return self.state.sessions.sessions[participant_id].clock

    def client(self) -> httpx.Client:
        return httpx.Client(base_url=self.http, headers={"Authorization": f"Bearer {self.token}"}, timeout=30)


def server_config(tmp_path: Path, **overrides) -> ServerSettings:
    """Server settings for tests: free port, a fresh SQLite file, simulated clock, short pauses."""
    values = {
        "port": free_port(),
        "db": tmp_path / "racelab.db",
        "clock": "simulated",
        "tick_pause_ms": 10.0,  # 100 states per second: below the flood limit of the socket
        "countdown_s": 0.4,
        "result_s": 0.2,
        "viser": False,
    }
    values.update(overrides)
    if values["viser"] and "viser_port" not in overrides:
        values["viser_port"] = free_port()
    return ServerSettings(**values)


def give_consent(base_url: str, token: str) -> str:
    """Answer the consent form 'I agree' for the participant with ``token``, as the page does.

    The server lets only a consenting participant race; returns the token.
    """
    headers = {"Authorization": f"Bearer {token}"}
    form = httpx.get(f"{base_url}/api/me/consent", headers=headers, timeout=30).json()
    answer = httpx.post(
        f"{base_url}/api/me/consent",
        json={"agree": True, "text_sha256": form["text_sha256"]},
        headers=headers,
        timeout=30,
    )
    answer.raise_for_status()
    return token

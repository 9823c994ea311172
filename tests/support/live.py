"""A real uvicorn server on a free port, in a thread, with a simulated clock and a real SQLite file."""

from __future__ import annotations

import socket
import threading
import time
from pathlib import Path

import httpx
import uvicorn

from app.server.config import ServerSettings
from app.server.main import create_app


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class LiveServer:
    """Handle of a running test server: base URLs, experimenter token, database path."""

    def __init__(self, config: ServerSettings):
        self.config = config
        self.app = create_app(config)
        self.server = uvicorn.Server(
            uvicorn.Config(self.app, host="127.0.0.1", port=config.port, log_level="warning", ws="websockets")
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
    answer = httpx.post(
        f"{base_url}/api/me/consent",
        json={"agree": True, "form": "test"},
        headers={"Authorization": f"Bearer {token}"},
        timeout=30,
    )
    answer.raise_for_status()
    return token

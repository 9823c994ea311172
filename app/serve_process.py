"""A real ``racelab serve`` in a process of its own, for what drives one from outside (the
benchmarks, the study rehearsal, the tests that restart or kill it): a free port, a new database
with its experimenter token, the start once ``/health`` answers, and a clean stop.

The server's output goes to a file beside its database (``DB.log``), never to a pipe nobody reads:
a server whose access log filled a pipe's 64 KiB would block in its next log line, its event loop
with it.
"""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

START_TIMEOUT_S = 60.0
"""How long a start waits for ``/health`` to answer [s]."""


class ServeFailed(RuntimeError):
    """``racelab serve`` exited or did not answer: one line saying why, with its log's path."""


def free_port() -> int:
    """A TCP port free on 127.0.0.1 now."""
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


def racelab_command(*args: str) -> list[str]:
    """The command line of ``racelab ARGS...`` with this interpreter."""
    return [sys.executable, "-m", "app.cli", *args]


def new_database(db: Path) -> str:
    """Create the RaceLab database ``db`` and return its experimenter token."""
    from app.storage.store import Store

    with Store(db) as store:
        return store.reset_experimenter_token()


def start_server_process(db: Path, port: int, *options: str) -> subprocess.Popen:
    """``racelab serve --port PORT --db DB OPTIONS...``, returned once ``/health`` answers.

    ServeFailed when it exits first (its last log line, usually the one-line error) or does not
    answer within ``START_TIMEOUT_S`` (then stopped). The caller stops it (``stop_server_process``).
    """
    import httpx

    env = {**os.environ, "SDL_VIDEODRIVER": "dummy", "SDL_AUDIODRIVER": "dummy"}
    command = racelab_command("serve", "--port", str(port), "--db", str(db), *options)
    log_path = Path(db).with_suffix(".log")
    with log_path.open("w") as log_file:
        server = subprocess.Popen(command, env=env, stdout=log_file, stderr=subprocess.STDOUT, text=True)
    deadline = time.monotonic() + START_TIMEOUT_S
    while time.monotonic() < deadline:
        if server.poll() is not None:
            lines = [line for line in log_path.read_text().splitlines() if line.strip()]
            last = lines[-1].removeprefix("racelab serve: error: ") if lines else "no output"
            raise ServeFailed(f"racelab serve did not start: {last} (its log: {log_path})")
        try:
            if httpx.get(f"http://127.0.0.1:{port}/health", timeout=1).status_code == 200:
                return server
        except httpx.TransportError:
            time.sleep(0.1)
    stop_server_process(server)
    raise ServeFailed(
        f"racelab serve did not answer /health within {START_TIMEOUT_S:g} s (its log: {log_path})"
    )


def stop_server_process(server: subprocess.Popen, timeout_s: float = 30.0) -> None:
    """End the server cleanly (SIGINT: it closes its database), killing it after ``timeout_s`` [s]."""
    if server.poll() is not None:
        return
    server.send_signal(signal.SIGINT)
    try:
        server.wait(timeout=timeout_s)
    except subprocess.TimeoutExpired:
        server.kill()
        server.wait()

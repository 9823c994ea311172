"""A scripted participant: drives whole trials over the real WebSocket, in a thread if asked."""

from __future__ import annotations

import asyncio
import json
import threading
from dataclasses import dataclass, field

import websockets

SHORT_TRIALS = ["trial.duration_s=20"]
"""Setting overrides for races of at most 20 s (100 steps), to keep tests fast; the rest is the paper's."""


def script_input(t: float) -> dict:
    """Full throttle; steer left for the first 2 s, right for the next 2 s, then straight."""
    steering = 0.6 if t < 2 else (-0.6 if t < 4 else 0.0)
    return {"steering": steering, "throttle": 1.0, "brake": 0.0}


@dataclass
class DriveLog:
    """What a scripted participant saw: every state and error message, and the inputs it sent by seq."""

    states: list[dict] = field(default_factory=list)
    errors: list[dict] = field(default_factory=list)
    sent: dict[int, dict] = field(default_factory=dict)


async def drive(
    url: str, *, trials: int = 1, start: threading.Event | None = None, log: DriveLog | None = None
):
    """Race ``trials`` trials: (wait for ``start``), send start, answer countdown and running states
    with inputs (a race starts only once the server has live input).

    Returns the DriveLog once the last trial has finished and the session is ready or done.
    """
    log = log or DriveLog()
    seq = 0
    async with websockets.connect(url) as ws:
        first = json.loads(await ws.recv())
        assert first["type"] == "state" and first["phase"] == "ready", first
        for _ in range(trials):
            if start is not None:
                while not start.is_set():
                    await asyncio.sleep(0.02)
            await ws.send(json.dumps({"type": "start"}))
            finished = False
            while True:
                message = json.loads(await asyncio.wait_for(ws.recv(), timeout=60))
                if message["type"] == "error":
                    log.errors.append(message)
                    continue
                log.states.append(message)
                if message["phase"] in ("countdown", "running"):
                    seq += 1
                    values = script_input(message["t"])
                    log.sent[seq] = values
                    await ws.send(json.dumps({"type": "input", "seq": seq, "t_client": seq * 16.7, **values}))
                finished = finished or message["phase"] == "finished"
                if finished and message["phase"] in ("ready", "done"):
                    break
    return log


class ScriptedParticipant:
    """``drive`` in a background thread: ``start()``, ``go.set()`` to begin racing, ``join()``."""

    def __init__(self, url: str, *, trials: int = 1, wait_for_go: bool = True):
        self.url, self.trials = url, trials
        self.go = threading.Event()
        if not wait_for_go:
            self.go.set()
        self.log = DriveLog()
        self.error: BaseException | None = None
        self.thread = threading.Thread(target=self._run, daemon=True, name="scripted-participant")

    def _run(self) -> None:
        try:
            asyncio.run(drive(self.url, trials=self.trials, start=self.go, log=self.log))
        except BaseException as error:  # reported by join()
            self.error = error

    def start(self) -> ScriptedParticipant:
        """Connect and wait for ``go``."""
        self.thread.start()
        return self

    def join(self, timeout: float = 120.0) -> DriveLog:
        """Wait for the races to end; re-raise what went wrong in the thread."""
        self.thread.join(timeout)
        if self.thread.is_alive():
            raise TimeoutError("the scripted participant did not finish")
        if self.error is not None:
            raise self.error
        return self.log

"""A participant over a real WebSocket that sends input at 60 Hz on its own clock, as the page does.

``Racer`` runs in a thread: it connects, sends start, then an input message every 1/60 s (with
raw device values) from its first state on, and keeps every message it sent, every state and
error it got, and how the server closed the socket. ``python -m tests.support.racer URL SECONDS``
runs one in a process of its own (to be stopped with SIGSTOP) and prints that log as JSON.
"""

from __future__ import annotations

import asyncio
import json
import math
import sys
import threading
import time
from dataclasses import asdict, dataclass, field

import websockets

INPUT_HZ = 60.0


@dataclass
class RaceLog:
    """What the racer sent and saw."""

    sent: list[dict] = field(default_factory=list)
    """Every input message, in the order sent."""
    running_t: list[float] = field(default_factory=list)
    """Race time t of every running state [s]."""
    running_arrivals: list[float] = field(default_factory=list)
    """Monotonic arrival time of every running state [s]."""
    errors: list[str] = field(default_factory=list)
    phases: list[str] = field(default_factory=list)
    aborted: list[str] = field(default_factory=list)
    """Why the last race did not count, from every ready state that says so."""
    close_code: int | None = None
    close_reason: str = ""


def input_message(seq: int, t_ms: float) -> dict:
    """A valid input message with raw values that change with ``seq``."""
    steering = round(0.5 * math.sin(seq / 20.0), 6)
    return {
        "type": "input",
        "seq": seq,
        "t_client": t_ms,
        "steering": steering,
        "throttle": 1.0,
        "brake": 0.0,
        "raw": {"axes": [-steering, 0.25, -1.0], "buttons": [0, 1, seq % 2], "keys": ["throttle"]},
    }


async def race(url: str, seconds: float, log: RaceLog, stop: threading.Event | None = None) -> RaceLog:
    """Start a trial and send input at 60 Hz for ``seconds`` (or until ``stop``), then close."""
    async with websockets.connect(url, max_queue=None) as ws:
        await ws.send(json.dumps({"type": "start"}))
        end = time.monotonic() + seconds
        started = asyncio.Event()

        async def send() -> None:
            await started.wait()
            period, next_at, seq = 1.0 / INPUT_HZ, time.monotonic(), 0
            while time.monotonic() < end and not (stop and stop.is_set()):
                seq += 1
                message = input_message(seq, round(time.monotonic() * 1e3, 3))
                await ws.send(json.dumps(message))
                log.sent.append(message)
                next_at += period  # after a stall, the backlog goes out at once (as a page's does)
                await asyncio.sleep(max(0.0, next_at - time.monotonic()))

        async def receive() -> None:
            while time.monotonic() < end and not (stop and stop.is_set()):
                try:
                    text = await asyncio.wait_for(ws.recv(), timeout=0.2)
                except TimeoutError:
                    continue
                message = json.loads(text)
                if message["type"] == "error":
                    log.errors.append(message["message"])
                elif message["type"] == "state":
                    log.phases.append(message["phase"])
                    if message.get("aborted"):
                        log.aborted.append(message["aborted"])
                    if message["phase"] in ("countdown", "running"):
                        started.set()
                    if message["phase"] == "running":
                        log.running_t.append(message["t"])
                        log.running_arrivals.append(time.monotonic())

        try:
            await asyncio.gather(send(), receive())
        except websockets.ConnectionClosed as closed:
            log.close_code = closed.rcvd.code if closed.rcvd else None
            log.close_reason = closed.rcvd.reason if closed.rcvd else ""
        await asyncio.sleep(0.3)  # let the last inputs be read before the socket closes
    return log


class Racer:
    """``race`` in a background thread: ``start()``, then ``stop()`` or wait, then ``join()``."""

    def __init__(self, url: str, seconds: float = 600.0):
        self.url, self.seconds = url, seconds
        self.log = RaceLog()
        self.stopped = threading.Event()
        self.error: BaseException | None = None
        self.thread = threading.Thread(target=self._run, daemon=True, name="racer")

    def _run(self) -> None:
        try:
            asyncio.run(race(self.url, self.seconds, self.log, self.stopped))
        except BaseException as error:  # reported by join()
            self.error = error

    def start(self) -> Racer:
        self.thread.start()
        return self

    def wait_running(self, states: int = 3, timeout: float = 30.0) -> None:
        """Until the racer got ``states`` running states."""
        deadline = time.monotonic() + timeout
        while len(self.log.running_t) < states:
            if time.monotonic() > deadline or not self.thread.is_alive():
                raise TimeoutError(f"no race: phases {self.log.phases[-5:]}, errors {self.log.errors[-3:]}")
            time.sleep(0.02)

    def stop(self) -> RaceLog:
        self.stopped.set()
        return self.join()

    def join(self, timeout: float = 60.0) -> RaceLog:
        self.thread.join(timeout)
        if self.thread.is_alive():
            raise TimeoutError("the racer did not stop")
        if self.error is not None:
            raise self.error
        return self.log


if __name__ == "__main__":
    result = asyncio.run(race(sys.argv[1], float(sys.argv[2]), RaceLog()))
    print(json.dumps(asdict(result)))

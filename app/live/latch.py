"""The latest input of a participant's session and how old it is: from the page connection that
drives (the newest socket) or from the server-host wheel. Each tick reads whatever came last."""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any

from app.live.protocol import InputMessage
from controllers.human import RELEASED, HumanInput

INPUT_TIMEOUT_S = 0.5
"""Input older than this counts as pedals released and wheel centred [s]."""


@dataclass
class InputState:
    """The latest input of a session and when it arrived (on the session's clock)."""

    inputs: HumanInput = RELEASED
    seq: int = -1
    t_client: float = 0.0
    received: float = -1e9
    connection: int | None = None
    """The page connection (socket) it came from, numbered from 1 per session [-]."""


class InputLatch:
    """The input a tick reads. clock: the session's (``now()`` [s]); timeout_s: older input is
    stale [s]; ``wheel``: the server-host wheel's reader, when the participant drives one."""

    def __init__(self, clock: Any, timeout_s: float = INPUT_TIMEOUT_S):
        self.clock = clock
        self.timeout_s = timeout_s
        self.latest = InputState()
        self.connections = 0
        """Page connections opened in this server session so far; the newest drives [-]."""
        self.active_connection: int | None = None
        """The connection whose input counts, None before one."""
        self.wheel: Any = None
        self._received: list[float] = []  # monotonic arrival times of the last second [s]

    def open_connection(self) -> int:
        """A new page connection, which drives from now on: its number (from 1)."""
        self.connections += 1
        self.active_connection = self.connections
        return self.connections

    def receives(self, connection: int | None) -> bool:
        """Whether a message of ``connection`` counts (only the active one's do); counts its arrival."""
        if connection != self.active_connection:
            return False
        now = time.monotonic()
        self._received.append(now)
        if len(self._received) > 240 or self._received[0] < now - 1.0:
            self._received = [t for t in self._received if t >= now - 1.0]
        return True

    def latch(self, message: InputMessage, connection: int | None) -> None:
        """Keep ``message`` as the latest input, unless it is older than the last one of the same
        connection (each connection numbers its messages from its own start)."""
        last = self.latest
        if connection == last.connection and message.seq <= last.seq and last.seq >= 0 and message.seq != 0:
            return  # out of order: an older message must not overwrite a newer one
        self.latest = InputState(
            HumanInput(message.steering, message.throttle, message.brake),
            message.seq,
            message.t_client,
            self.clock.now(),
            connection,
        )

    def read(self) -> tuple[InputState | None, HumanInput, bool, float]:
        """The latched message the input comes from (None for the wheel), the input a tick uses
        now, whether it is stale (then released), and its age [s]; read once, so the message and
        the input are the same one even while the socket latches a newer message."""
        if self.wheel is not None:  # a wheel held still sends no events: judge it by its polling
            sample = self.wheel.latest()
            age = time.monotonic() - sample.polled_s
            if not sample.connected or age > self.timeout_s:
                return None, RELEASED, True, age
            return None, sample.inputs, False, age
        latest = self.latest
        age = self.clock.now() - latest.received
        if age > self.timeout_s:
            return latest, RELEASED, True, age
        return latest, latest.inputs, False, age

    def goes_stale_at(self, at: float) -> bool:
        """Whether the page's input, fresh now, is stale at ``at`` [s] on the session's clock
        (never for the wheel, nor for input already stale)."""
        if self.wheel is not None:
            return False
        received = self.latest.received
        return self.clock.now() - received <= self.timeout_s < at - received

    def current(self) -> tuple[HumanInput, bool, float]:
        """The input a tick uses now, whether it is stale (then released), and its age [s]."""
        return self.read()[1:]

    def received_hz(self) -> float:
        """Input messages received in the last second [1/s]."""
        now = time.monotonic()
        return float(sum(1 for t in self._received if t >= now - 1.0))

"""The session loop's clocks: real time, or simulated time that runs as fast as it can."""

from __future__ import annotations

import asyncio
import time


class RealClock:
    """Monotonic wall time [s]."""

    simulated = False

    def now(self) -> float:
        """Seconds on a monotonic clock [s]."""
        return time.monotonic()

    async def sleep_until(self, deadline: float) -> None:
        """Wait until ``deadline`` [s] on this clock."""
        delay = deadline - time.monotonic()
        if delay > 0:
            await asyncio.sleep(delay)


class SimulatedClock:
    """Time that jumps to each deadline; ``pause_s`` of real time lets messages in between ticks."""

    simulated = True

    def __init__(self, pause_s: float = 0.002):
        self._now = 0.0
        self.pause_s = pause_s

    def now(self) -> float:
        """Simulated seconds since the server started [s]."""
        return self._now

    async def sleep_until(self, deadline: float) -> None:
        """Yield ``pause_s`` real seconds, then jump to ``deadline`` [s]."""
        await asyncio.sleep(self.pause_s)
        self._now = max(self._now, deadline)

"""The session loop's clocks: real time, or simulated time that runs as fast as it can.

Both say what time it is, wait for a deadline, and run a race's steps on a dt schedule
(``ticks``): real time on the step timer's thread (``app.live.step_timer``), so that a busy
event loop never delays a tick; simulated time in the loop's executor after each jump.
"""

from __future__ import annotations

import asyncio
import time
from collections.abc import AsyncIterator, Callable
from concurrent.futures import Executor
from typing import Any, Protocol

from app.live.step_timer import shared_timer

INPUT_PATIENCE_S = 0.5
"""Real time a simulated race step waits for the page's next input before that input goes stale [s]."""


class Clock(Protocol):
    """What a session needs of its clock: the time now [s], a sleep until a deadline [s], and its
    steps at a deadline and every dt after (``RealClock``, ``SimulatedClock``, a test's).
    ``goes_stale_at(t)``: whether the input, fresh now, is stale at time ``t`` [s] (the latch's)."""

    def now(self) -> float: ...

    async def sleep_until(self, deadline: float) -> None: ...

    def ticks(
        self,
        deadline: float,
        dt: float,
        fn: Callable[[], Any],
        more: Callable[[Any], bool],
        executor: Executor,
        *,
        spread: bool = False,
        goes_stale_at: Callable[[float], bool] | None = None,
    ) -> AsyncIterator[tuple[float, Any]]: ...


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

    async def ticks(
        self,
        deadline: float,
        dt: float,
        fn: Callable[[], Any],
        more: Callable[[Any], bool],
        executor: Executor,
        *,
        spread: bool = False,
        goes_stale_at: Callable[[float], bool] | None = None,
    ) -> AsyncIterator[tuple[float, Any]]:
        """``(how late it began [s], fn())`` of a step at ``deadline`` and every ``dt`` [s] after
        while ``more(result)``, run on the step timer's thread (``executor`` is not used): each
        step is scheduled there the moment the last one ends, not when this loop gets to it.
        ``spread``: the first step may come up to ``dt`` earlier, at the phase farthest from the
        other sessions' steps (``StepTimer.chain``). ``goes_stale_at`` is not used: real time
        waits for no one."""
        del executor, goes_stale_at
        loop = asyncio.get_running_loop()
        results: asyncio.Queue = asyncio.Queue()

        def deliver(late: float, result: Any) -> None:
            loop.call_soon_threadsafe(results.put_nowait, (late, result))

        stop = shared_timer().chain(deadline, dt, fn, deliver, more, spread=spread)
        try:
            while True:
                late, result = await results.get()
                if isinstance(result, Exception):
                    raise result
                yield late, result
                if not more(result):
                    return
        finally:
            stop.set()


class SimulatedClock:
    """Time that jumps to each deadline; ``pause_s`` of real time lets messages in between ticks.

    Input staleness is judged in race time, and race time does not outrun a page that still
    sends: a step at which the input would go stale waits up to ``input_patience_s`` of real
    time for a newer message first (``ticks``). A page slowed by a loaded machine then slows the
    race instead of going stale; a page that stopped sending goes stale as on the real clock.
    """

    simulated = True

    def __init__(self, pause_s: float = 0.002, input_patience_s: float = INPUT_PATIENCE_S):
        self._now = 0.0
        self.pause_s = pause_s
        self.input_patience_s = input_patience_s

    def now(self) -> float:
        """Simulated seconds since the server started [s]."""
        return self._now

    async def sleep_until(self, deadline: float) -> None:
        """Yield ``pause_s`` real seconds, then jump to ``deadline`` [s]."""
        await asyncio.sleep(self.pause_s)
        self._now = max(self._now, deadline)

    async def ticks(
        self,
        deadline: float,
        dt: float,
        fn: Callable[[], Any],
        more: Callable[[Any], bool],
        executor: Executor,
        *,
        spread: bool = False,
        goes_stale_at: Callable[[float], bool] | None = None,
    ) -> AsyncIterator[tuple[float, Any]]:
        """``(lateness [s], fn())`` of a step at ``deadline`` and every ``dt`` [s] after while
        ``more(result)``: jump to each deadline, then run ``fn`` in ``executor`` (``spread`` is
        not used: simulated steps never wait for each other). Before a deadline at which
        ``goes_stale_at`` says the input would go stale, wait for newer input (``wait_for_input``)."""
        del spread
        loop = asyncio.get_running_loop()
        while True:
            if goes_stale_at is not None:
                await self.wait_for_input(deadline, goes_stale_at)
            await self.sleep_until(deadline)
            began = self.now()
            result = await loop.run_in_executor(executor, fn)
            yield began - deadline, result
            if not more(result):
                return
            deadline = (began if began - deadline > dt else deadline) + dt

    async def wait_for_input(self, deadline: float, goes_stale_at: Callable[[float], bool]) -> None:
        """Hold race time while the input would be stale at ``deadline`` [s], for at most
        ``input_patience_s`` of real time."""
        give_up = time.monotonic() + self.input_patience_s
        while goes_stale_at(deadline) and time.monotonic() < give_up:
            await asyncio.sleep(0.001)

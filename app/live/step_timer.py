"""Race steps at their deadlines, on one thread of their own rather than on the event loop.

The event loop of a busy server (many sessions' 60 Hz input, their state messages, the Viser
views) can be tens of milliseconds behind; a tick that waited for the loop to wake it would be
that late. ``StepTimer`` keeps the deadlines itself: one thread sleeps until the earliest one,
runs that step (reading the latest input, moving the robots) and hands the result back to the
session's coroutine, which stores and broadcasts it on the loop. How late each step began is
measured on this thread, when it begins.

Steps due at the same moment run one after the other, in deadline order (a step of the paper's
race takes about 0.1-0.3 ms of CPU, 0.5-1.5 ms on a slow VM while other threads want the GIL).
So that sessions started together do not queue behind each other at every tick, a chain may
``spread``: its first step moves earlier, by less than one period, to the phase of the period
farthest from every other chain's next step (``free_phase``).
"""

from __future__ import annotations

import heapq
import itertools
import logging
import threading
import time
from collections.abc import Callable
from concurrent.futures import Future
from typing import Any

log = logging.getLogger(__name__)


class StepTimer:
    """Runs ``fn()`` at ``deadline`` (``time.monotonic`` seconds) on its thread; ``submit`` gives a
    future of ``(lateness [s], fn's result)``, lateness measured when ``fn`` began."""

    def __init__(self, name: str = "race-clock"):
        self._queue: list[tuple[float, int, Callable[[], Any], Future]] = []
        self._order = itertools.count()  # ties: first submitted first
        self._wake = threading.Condition()
        self._closed = False
        self._next_steps: dict[int, float] = {}
        """Each running chain's next deadline [s, monotonic], by chain number."""
        self._chains = itertools.count()
        self._thread = threading.Thread(target=self._run, name=name, daemon=True)
        self._thread.start()

    def submit(self, deadline: float, fn: Callable[[], Any]) -> Future:
        """Schedule ``fn`` for ``deadline`` [s, monotonic]; a past deadline runs as soon as possible."""
        future: Future = Future()
        with self._wake:
            if self._closed:
                raise RuntimeError("the step timer is closed")
            heapq.heappush(self._queue, (deadline, next(self._order), fn, future))
            self._wake.notify()
        return future

    def chain(
        self,
        deadline: float,
        dt: float,
        fn: Callable[[], Any],
        deliver: Callable[[float, Any], None],
        more: Callable[[Any], bool],
        *,
        spread: bool = False,
    ) -> threading.Event:
        """Run ``fn`` at ``deadline``, then again every ``dt`` [s] while ``more(result)``, each time
        calling ``deliver(lateness [s], result)`` on this thread (``result`` is the exception when
        ``fn`` raised; the chain ends there). A step that began more than ``dt`` late starts a new
        schedule from then (no burst to catch up). The next step is scheduled here, the moment one
        ends, so a busy event loop never delays it. With ``spread`` the first step comes at the
        free phase (``free_phase``) in the period before ``deadline``, not before now. Set the
        returned event to end the chain before its next step."""
        stop = threading.Event()
        chain = next(self._chains)

        def run_at(when: float) -> None:
            def link() -> None:
                if stop.is_set():
                    self._forget(chain)
                    return
                began = time.monotonic()
                try:
                    result = fn()
                    again = more(result)
                except Exception as exc:  # handed to the session's coroutine, which raises it
                    result, again = exc, False
                deliver(began - when, result)
                if again and not stop.is_set():
                    run_at((began if began - when > dt else when) + dt)
                else:
                    self._forget(chain)

            with self._wake:
                self._next_steps[chain] = when
            self.submit(when, link)

        if spread:
            with self._wake:
                others = list(self._next_steps.values())
            earliest = max(deadline - dt, time.monotonic())
            deadline = earliest + (free_phase(others, dt) - earliest) % dt
        run_at(deadline)
        return stop

    def _forget(self, chain: int) -> None:
        with self._wake:
            self._next_steps.pop(chain, None)

    def close(self) -> None:
        """Stop the thread; steps not yet begun are cancelled."""
        with self._wake:
            self._closed = True
            pending, self._queue = self._queue, []
            self._wake.notify()
        for *_, future in pending:
            future.cancel()

    def _run(self) -> None:
        while True:
            with self._wake:
                while not self._closed:
                    if self._queue:
                        delay = self._queue[0][0] - time.monotonic()
                        if delay <= 0:
                            break
                        self._wake.wait(delay)
                    else:
                        self._wake.wait()
                if self._closed:
                    return
                deadline, _, fn, future = heapq.heappop(self._queue)
            if not future.set_running_or_notify_cancel():
                continue
            late = time.monotonic() - deadline
            try:
                future.set_result((late, fn()))
            except BaseException as exc:  # the session's coroutine re-raises it
                future.set_exception(exc)


def free_phase(deadlines: list[float], dt: float) -> float:
    """The phase in [0, dt) [s] farthest from every deadline's phase (``deadline % dt``): the
    middle of the widest gap between them around the period; 0 when there is none."""
    phases = sorted(d % dt for d in deadlines)
    if not phases:
        return 0.0
    gaps = [(b - a, a) for a, b in zip(phases, [*phases[1:], phases[0] + dt], strict=True)]
    width, start = max(gaps)
    return (start + width / 2) % dt


_shared: StepTimer | None = None
_shared_lock = threading.Lock()


def shared_timer() -> StepTimer:
    """The process's step timer (started on first use)."""
    global _shared
    with _shared_lock:
        if _shared is None:
            _shared = StepTimer()
        return _shared

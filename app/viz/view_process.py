"""The live Viser view in a process of its own, so that drawing never takes the race's interpreter.

At 40 sessions the Viser server in the web process (its websocket thread, the encoding of every
scene message, the animator's 60 Hz passes over 40 clients) held about a quarter of that
process's GIL time, and every race step waits for the GIL. Here a child process runs the
:class:`~app.viz.live.LiveView`; the web process keeps a ``ViewProcess`` with the same methods.

What crosses the pipe (pickled):

- to the child: ``("draw", [(participant_id, snapshot | None, motion, clock_offset_s), ...])``,
  only the newest update of each participant since the last send (a view that falls behind skips
  states, never queues them); ``("forget", id)``; ``("stop",)``.
- from the child: ``("ready", port)`` or ``("failed", reason)`` once; ``("status",
  {participant_id: (view_state, observers, clients)})`` every ``STATUS_EVERY_S``.

The child's Viser server listens on 127.0.0.1 only: browsers reach it through the server's
proxy (``app.server.routers.view_proxy``), which checks their pairing id (``pairings``, kept
here in the web process) and opens ``pairing.client_path`` with ``proxy_secret``, a random secret
only this process and the child know.

The child reads a session's clock as ``time.monotonic() + clock_offset_s`` (the offset of the
session's clock when the update was sent: 0 for real time; a simulated clock's jumps show at the
next update). A sender thread in the web process does the pickling, so the event loop only
files the update. The child ignores SIGINT (Ctrl-C on ``racelab serve`` stops the server, which
then stops the child) and exits when the pipe closes, so a killed server leaves no view behind.
"""

from __future__ import annotations

import logging
import multiprocessing
import os
import secrets
import signal
import threading
import time
from dataclasses import dataclass

from app.viz.live import FRAME_HZ, snapshot_of
from app.viz.motion import RaceMotion
from app.viz.pairing import OBSERVER_TTL_S, PAIRING_TTL_S, Pairings, client_path
from app.viz.scene import RaceSnapshot
from controllers.config import Settings

log = logging.getLogger(__name__)

STATUS_EVERY_S = 0.1
"""How often the child reports each participant's view state and clients [s]."""
START_TIMEOUT_S = 60.0
"""How long the web process waits for the child's Viser server to listen [s]."""
VIEW_HOST = "127.0.0.1"
"""Where the child's Viser server listens, whatever ``racelab serve --host`` says."""


_NO_CLIENT = ("none", 0, 0)
"""The status of a participant no Viser client follows: (view state, observers, clients)."""


class ViewUnavailable(RuntimeError):
    """The view's process is not running (it failed or was stopped)."""


class ViewProcess:
    """The web process's handle of the live view running in its own process (LiveView's methods)."""

    def __init__(
        self,
        *,
        port: int,
        settings: Settings,
        pairing_ttl_s: float = PAIRING_TTL_S,
        observer_ttl_s: float = OBSERVER_TTL_S,
        frame_hz: float = FRAME_HZ,
        nice: int = 0,
    ):
        self.pairings = Pairings(ttl_s=pairing_ttl_s, observer_ttl_s=observer_ttl_s)
        """The open pairing ids of the browsers' views (claimed by the server's view proxy)."""
        self.proxy_secret = secrets.token_urlsafe(32)
        """What a connection to the child must carry in its path (``pairing.client_path``)."""
        context = multiprocessing.get_context("spawn")  # the web process has threads: no fork
        self._conn, child = context.Pipe()
        self._process = context.Process(
            target=serve_views,
            args=(child, port, settings, self.proxy_secret, frame_hz, logging.getLogger().level, nice),
            name="racelab-viser",
            daemon=True,
        )
        self._process.start()
        child.close()
        if not self._conn.poll(START_TIMEOUT_S):
            self._process.kill()
            raise ViewUnavailable(f"the 3D view's process did not start within {START_TIMEOUT_S:.0f} s")
        try:
            kind, payload = self._conn.recv()
        except EOFError:  # it died before a word (an import error: the child's stderr says which)
            kind, payload = "failed", f"the process ended with exit code {self._process.exitcode}"
        if kind != "ready":
            self._process.join(timeout=5.0)
            raise ViewUnavailable(f"the 3D view could not start: {payload}")
        self.port: int = payload
        """The port the child's Viser server listens on (on ``VIEW_HOST``)."""
        self._status: dict[str, tuple[str, int, int]] = {}
        self._pending: dict[str, tuple[RaceSnapshot | None, RaceMotion | None, float]] = {}
        self._controls: list[tuple] = []
        self._wake = threading.Condition()
        self._alive = True
        self._sender = threading.Thread(target=self._send_loop, name="viser-sender", daemon=True)
        self._receiver = threading.Thread(target=self._receive_loop, name="viser-receiver", daemon=True)
        self._sender.start()
        self._receiver.start()

    @property
    def alive(self) -> bool:
        """Whether the child still runs."""
        return self._alive and self._process.is_alive()

    # --- what the sessions call ----------------------------------------------------------------
    def update(self, session, state=None) -> None:
        """File ``session``'s state (its StateMessage of this change, else built now) for drawing."""
        try:
            snapshot = snapshot_of(session, state)
        except Exception:  # drawing never stops a race
            log.exception("live view: cannot read the state of %s", session.participant_id)
            return
        self._file(session, snapshot)

    def wake(self, session) -> None:
        """The session's arcs changed between two states (a sub-step): send the new motion."""
        self._file(session, None)

    def _file(self, session, snapshot: RaceSnapshot | None) -> None:
        offset = session.clock.now() - time.monotonic()
        pid = session.participant_id
        with self._wake:
            if snapshot is None and pid in self._pending:  # a motion after an unsent draw: keep both
                snapshot = self._pending[pid][0]
            self._pending[pid] = (snapshot, session.motion, offset)
            self._wake.notify()

    # --- what the HTTP API calls ---------------------------------------------------------------
    @property
    def pairing_ttl_s(self) -> float:
        """How long an unused participant's pairing id stays valid [s]."""
        return self.pairings.ttl_s

    def pair(self, participant_id: str, role: str = "participant") -> str:
        """A pairing id for a 3D view of ``participant_id``'s race as ``role`` (a client may
        connect with it at once)."""
        if not self.alive:
            raise ViewUnavailable("the 3D view's process is not running")
        return self.pairings.issue(participant_id, role)

    def upstream_url(self, role: str, participant_id: str) -> str:
        """The child's websocket URL for a proxied client of ``participant_id``'s race as ``role``."""
        return f"ws://{VIEW_HOST}:{self.port}{client_path(self.proxy_secret, role, participant_id)}"

    def view_state(self, participant_id: str) -> str:
        """The participant's own 3D view: 'none', 'paired', 'drawing' or 'frozen' (as of the
        child's last report, at most ``STATUS_EVERY_S`` old)."""
        return self._status.get(participant_id, _NO_CLIENT)[0]

    def observers(self, participant_id: str) -> int:
        """Experimenter clients watching the participant's race."""
        return self._status.get(participant_id, _NO_CLIENT)[1]

    def clients(self, participant_id: str) -> int:
        """Viser clients (participant's and observers') following the participant's race."""
        return self._status.get(participant_id, _NO_CLIENT)[2]

    def forget(self, participant_id: str) -> None:
        """Drop what the view keeps of a participant's session (it was deleted)."""
        self.pairings.forget(participant_id)
        with self._wake:
            self._pending.pop(participant_id, None)
            self._controls.append(("forget", participant_id))
            self._wake.notify()

    def stop(self, timeout_s: float = 5.0) -> None:
        """Stop the child (its Viser server closes its clients) and the threads."""
        with self._wake:
            was_alive, self._alive = self._alive, False
            self._controls.append(("stop",))
            self._wake.notify()
        if was_alive:
            self._sender.join(timeout=timeout_s)
        self._process.join(timeout=timeout_s)
        if self._process.is_alive():
            self._process.kill()
            self._process.join(timeout=timeout_s)
        self._conn.close()

    # --- the pipe --------------------------------------------------------------------------------
    def _send_loop(self) -> None:
        while True:
            with self._wake:
                while self._alive and not self._pending and not self._controls:
                    self._wake.wait()
                controls, self._controls = self._controls, []
                pending, self._pending = self._pending, {}
            if not pending and not controls:  # the child is gone and nothing is left to send
                return
            try:
                if pending:
                    self._conn.send(("draw", [(pid, *update) for pid, update in pending.items()]))
                for message in controls:
                    self._conn.send(message)
            except (OSError, ValueError):  # the child is gone; _receive_loop says so
                return
            if any(message[0] == "stop" for message in controls):
                return

    def _receive_loop(self) -> None:
        while True:
            try:
                message = self._conn.recv()
            except (EOFError, OSError):
                break
            kind = message[0]
            if kind == "status":
                self._status = message[1]
        with self._wake:
            if self._alive:
                log.error(
                    "live view: its process ended (exit code %s); the 3D view is gone", self._process.exitcode
                )
            self._alive = False
            self._status = {}
            self._wake.notify()


@dataclass
class _Feed:
    """The child's copy of one session: what the animator reads (``motion``, ``clock.now()``)."""

    participant_id: str
    motion: RaceMotion | None = None
    offset_s: float = 0.0

    @property
    def clock(self) -> _Feed:
        return self

    def now(self) -> float:
        """The session's clock [s]: monotonic time plus the offset of the last update."""
        return time.monotonic() + self.offset_s


def serve_views(
    conn, port: int, settings: Settings, proxy_secret: str, frame_hz: float, level: int, nice: int
) -> None:
    """The child's main: a LiveView on ``VIEW_HOST`` fed from ``conn`` until ``("stop",)`` or the
    pipe closes; it runs ``nice`` steps below the web process (the race's steps first when the
    cores are busy)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    os.nice(nice)
    logging.basicConfig(level=level, format="%(levelname)s %(name)s: %(message)s")
    from app.viz.live import LiveView

    try:
        view = LiveView(
            host=VIEW_HOST, port=port, settings=settings, proxy_secret=proxy_secret, frame_hz=frame_hz
        )
    except Exception as exc:  # a port in use, say: the web process names it
        conn.send(("failed", f"{type(exc).__name__}: {exc}"))
        return
    send_lock = threading.Lock()

    def send(message: tuple) -> None:
        with send_lock:
            conn.send(message)

    send(("ready", view.port))
    feeds: dict[str, _Feed] = {}
    stopped = threading.Event()

    def report() -> None:
        while not stopped.wait(STATUS_EVERY_S):
            try:
                send(("status", view.status()))
            except (OSError, ValueError):
                return

    reporter = threading.Thread(target=report, name="viser-status", daemon=True)
    reporter.start()
    try:
        while True:
            try:
                message = conn.recv()
            except (EOFError, OSError):
                break
            kind = message[0]
            if kind == "draw":
                for pid, snapshot, motion, offset in message[1]:
                    feed = feeds.setdefault(pid, _Feed(pid))
                    feed.motion, feed.offset_s = motion, offset
                    if snapshot is not None:
                        view.show(pid, snapshot, feed)
                    else:
                        view.wake()
            elif kind == "forget":
                feeds.pop(message[1], None)
                view.forget(message[1])
            elif kind == "stop":
                break
    finally:
        stopped.set()
        view.stop()
        conn.close()

"""The live Viser view: one ViserServer, one scene per connected client, each its own participant's race.

A client is paired with a participant when it connects: the server's view proxy
(``app.server.routers.view_proxy``) opens it with the path ``/client/<secret>/<role>/<participant>``
(``app.viz.pairing.client_path``) once it has checked the browser's pairing id; a connection
without this process's secret (one that did not come through the server) shows nothing but a
notice. Every session change (each tick, each phase change) is turned
into a :class:`~app.viz.scene.RaceSnapshot` and drawn into the scenes of that participant's
clients (``ClientView``), each as one atomic update. An unpaired client sees a notice instead of
a race.

Smooth motion: Viser applies node updates as they arrive and interpolates nothing, so an
animator thread samples every session's current arcs (``Session.motion``) at ``frame_hz`` and
moves each client's robots and camera (``ClientView.frame``); Viser's client replays the frames
at the server's pace. A client whose robots stand still gets no frames.
"""

from __future__ import annotations

import logging
import threading
import time

import numpy as np
import viser

from app.viz.client_view import ClientView
from app.viz.pairing import client_from_path
from app.viz.scene import Pose, RaceSnapshot, RivalSnapshot
from controllers.config import Settings

log = logging.getLogger(__name__)

UNPAIRED_NOTICE = "This view is not paired with a participant: reload the participant page."
"""What a client sees whose websocket path carries no valid pairing id."""


FRAME_HZ = 60.0
"""Default rate at which the animator moves the robots of every watching client [1/s]."""
ANIMATOR_BUDGET = 0.15
"""Share of one core the animator may take [-]: with many clients it lowers its frame rate (a
pass over all clients that costs 3 ms runs at most every 20 ms) so that the sessions' ticks,
which share the process, stay on time."""


class LiveView:
    """One ViserServer drawing every live session into its own clients' scenes."""

    def __init__(
        self,
        *,
        host: str,
        port: int,
        settings: Settings,
        proxy_secret: str,
        frame_hz: float = FRAME_HZ,
    ):
        self.settings = settings
        self.frame_hz = frame_hz
        self.proxy_secret = proxy_secret
        self._lock = threading.Lock()
        self._views: dict[int, ClientView] = {}
        self._latest: dict[str, RaceSnapshot] = {}
        self._sessions: dict[str, object] = {}
        self.period_s = 1.0 / frame_hz
        """The animator's current time between passes [s] (longer than 1 / frame_hz under load)."""
        self.frame_s: list[float] = []
        """Wall time of recent animator passes over all clients [s] (the last 600)."""
        self.server = viser.ViserServer(host=host, port=port, verbose=False)
        # Viser's share tunnel is never wanted: its request handler calls this attribute by name
        self.server.request_share_url = _no_share_url  # type: ignore[method-assign]
        self.server.on_client_connect(self._connect)
        self.server.on_client_disconnect(self._disconnect)
        self._stop = threading.Event()
        self._wake = threading.Event()
        self._animator = threading.Thread(target=self._animate, name="viser-animator", daemon=True)
        self._animator.start()

    @property
    def port(self) -> int:
        """The port Viser really got (it moves on to the next free one if asked for a taken one)."""
        return self.server.get_port()

    def views(self, participant_id: str) -> list[ClientView]:
        """The connected clients paired with ``participant_id``."""
        with self._lock:
            return [v for v in self._views.values() if v.participant_id == participant_id]

    def update(self, session, state=None) -> None:
        """Draw ``session``'s state (``state``, its StateMessage of this change, else built now)
        for its clients; the session manager calls this on every session change."""
        try:
            snapshot = snapshot_of(session, state)
        except Exception:  # drawing never stops a race
            log.exception("live view: cannot read the state of %s", session.participant_id)
            return
        self.show(session.participant_id, snapshot, session)

    def show(self, participant_id: str, snapshot: RaceSnapshot, source) -> None:
        """Draw ``snapshot`` for the participant's clients; ``source`` is what the animator reads
        the robots' arcs from (``.motion``, ``.clock.now()``): the session, or its copy in the
        view's own process (``app.viz.view_process``)."""
        with self._lock:
            self._latest[participant_id] = snapshot
            self._sessions[participant_id] = source
        self.wake()
        for view in self.views(participant_id):
            try:
                view.draw(snapshot)
            except Exception:  # a client that left mid-draw; the next tick draws the others
                log.exception("live view: drawing for client %s failed", view.client.client_id)

    def status(self) -> dict[str, tuple[str, int, int]]:
        """Per participant with a client: (``view_state``, observers, clients), from one look at
        the clients."""
        with self._lock:
            views = list(self._views.values())
        followed: dict[str, list[ClientView]] = {}
        for view in views:
            followed.setdefault(view.participant_id, []).append(view)
        now = time.monotonic()
        return {pid: (_view_state(vs, now), _observers(vs), len(vs)) for pid, vs in followed.items()}

    def view_state(self, participant_id: str) -> str:
        """The participant's own 3D view: 'none' (no client), 'paired', 'drawing' or 'frozen'
        (see ``ClientView.health``); the best of its clients."""
        return _view_state(self.views(participant_id), time.monotonic())

    def observers(self, participant_id: str) -> int:
        """Experimenter clients watching the participant's race."""
        return _observers(self.views(participant_id))

    def wake(self, *_args) -> None:
        """A session's arcs changed: draw a frame now rather than at the next frame time, so that
        a new step shows without waiting up to 1 / frame_hz."""
        self._wake.set()

    def stop(self) -> None:
        """Stop the animator and the Viser server."""
        self._stop.set()
        self._wake.set()
        self._animator.join(timeout=2.0)
        self.server.stop()

    def forget(self, participant_id: str) -> None:
        """Drop what is kept of a participant's session (it was deleted)."""
        with self._lock:
            self._latest.pop(participant_id, None)
            self._sessions.pop(participant_id, None)

    # --- animation ----------------------------------------------------------------------------
    def _animate(self) -> None:
        nominal = 1.0 / self.frame_hz
        deadline = time.monotonic()
        cost = 0.0  # smoothed wall time of a pass over all clients [s]
        while not self._stop.is_set():
            started = time.monotonic()
            self.animate_once()
            spent = time.monotonic() - started
            self.frame_s = [*self.frame_s[-599:], spent]
            cost = 0.9 * cost + 0.1 * spent
            period = max(nominal, cost / ANIMATOR_BUDGET)
            self.period_s = period
            deadline += period
            delay = deadline - time.monotonic()
            if delay < -period:  # far behind (a stall): start a new schedule, do not burst
                deadline, delay = time.monotonic(), 0.0
            if self._wake.wait(max(delay, 0.0)):  # woken by a new step: a frame now, then on schedule
                self._wake.clear()
                deadline = time.monotonic()

    def animate_once(self) -> int:
        """Move every client's robots to where its session's arcs have them now; frames sent."""
        with self._lock:
            views = list(self._views.values())
            sessions = dict(self._sessions)
        sent = 0
        for view in views:
            session = sessions.get(view.participant_id)
            motion = getattr(session, "motion", None) if session is not None else None
            try:
                now = session.clock.now() if session is not None else 0.0
                sent += view.frame(motion, now)
            except Exception:  # a client that left mid-frame; the others go on
                log.debug("live view: frame for client %s failed", view.client.client_id, exc_info=True)
        return sent

    # --- clients ------------------------------------------------------------------------------
    def _connect(self, client: viser.ClientHandle) -> None:
        path = _request_path(self.server, client.client_id)
        paired = client_from_path(path, self.proxy_secret)
        if paired is None:
            log.info("live view: client %s did not come through the server", client.client_id)
            client.gui.add_markdown(UNPAIRED_NOTICE)
            client.scene.add_label("/notice", UNPAIRED_NOTICE, position=(0.0, 0.0, 0.0))
            return
        role, participant_id = paired
        view = ClientView(client, participant_id=participant_id, settings=self.settings, role=role)
        with self._lock:
            self._views[client.client_id] = view
            latest = self._latest.get(participant_id)
        if latest is not None:
            view.draw(latest)
        log.info("live view: client %s follows %s as %s", client.client_id, participant_id, role)

    def _disconnect(self, client: viser.ClientHandle) -> None:
        with self._lock:
            self._views.pop(client.client_id, None)


def _no_share_url(*_args, **_kwargs) -> None:
    """Stands in for ViserServer.request_share_url: no share tunnel is ever opened."""
    log.debug("live view: a share URL was asked for; the share feature is off")


def _request_path(server: viser.ViserServer, client_id: int) -> str | None:
    """The path of the websocket request that opened ``client_id`` (``pairing.client_path``).

    Viser (1.1) has no public accessor for the handshake request, so this reads its live
    connection table; tests/browser/test_race_page.py fails if that ever changes.
    """
    connection = server._websock_server._live_connections.get(client_id)
    request = getattr(connection, "request", None)
    return getattr(request, "path", None)


def snapshot_of(session, state=None) -> RaceSnapshot:
    """The drawable state of a live session: its state message (``state``, else built now) plus
    the opponent predictions."""
    state = state if state is not None else session.state()
    decision = session.last_decision
    predicted = (
        np.asarray(decision.game.opponent_predictions(), dtype=float)
        if decision is not None
        else np.zeros((0, 0, 2))
    )
    return RaceSnapshot(
        phase=state.phase,
        ego=Pose(state.ego.x, state.ego.y, state.ego.theta),
        opponent=Pose(state.opponent.x, state.opponent.y, state.opponent.theta),
        best=np.asarray(state.best, dtype=float).reshape(-1, 2),
        fail_safe=np.asarray(state.fail_safe, dtype=float).reshape(-1, 2),
        mixed=np.asarray(state.mixed, dtype=float).reshape(-1, 2),
        predicted=predicted,
        belief=np.asarray(state.belief, dtype=float),
        potential=float(state.potential),
        layers=frozenset(getattr(session, "view_layers", ())),
        chasers=tuple(Pose(c.x, c.y, c.theta) for c in state.chasers),
        own_chaser=state.own_chaser,
        rivals=rival_snapshots(decision) if state.chasers else (),
        threat=getattr(decision, "threat", 0) if decision is not None else 0,
    )


def rival_snapshots(decision) -> tuple[RivalSnapshot, ...]:
    """Each chaser's belief, P_c and the ego's reference against it alone (the level-(k* + 1)
    candidate of the game against that chaser) at ``decision``; empty without one."""
    out = []
    for part in getattr(decision, "rivals", ()) if decision is not None else ():
        game = part.game
        level = min(part.estimated_level + 1, len(game.ego_choice) - 1)
        reference = game.trajectories("ego", [game.ego_choice[level]])[0].points()
        out.append(RivalSnapshot(tuple(float(p) for p in part.belief), float(part.potential), reference))
    return tuple(out)


def _view_state(views: list[ClientView], now_s: float) -> str:
    """The best health of the participant clients among ``views`` (``LiveView.view_state``)."""
    states = {v.health(now_s) for v in views if v.role == "participant"}
    for state in ("drawing", "frozen", "paired"):
        if state in states:
            return state
    return "none"


def _observers(views: list[ClientView]) -> int:
    """How many of ``views`` are experimenter clients."""
    return sum(v.role == "observer" for v in views)

"""The live Viser view: one ViserServer, one scene per connected client, each its own participant's race.

A client is paired with a participant when it connects: the participant page opens it with the
websocket path ``/pair/<id>`` (see ``app.viz.pairing``). Every session change (each tick, each
phase change) is turned into a :class:`~app.viz.scene.RaceSnapshot` and drawn into the scenes of
that participant's clients (``ClientView``), each as one atomic update. An unpaired client sees
a notice instead of a race.
"""

from __future__ import annotations

import logging
import threading

import numpy as np
import viser

from app.viz.client_view import ClientView
from app.viz.pairing import PAIRING_TTL_S, Pairings, pairing_id_from_path
from app.viz.scene import Pose, RaceSnapshot
from controllers.config import Settings

log = logging.getLogger(__name__)

UNPAIRED_NOTICE = "This view is not paired with a participant: reload the participant page."
"""What a client sees whose websocket path carries no valid pairing id."""


class LiveView:
    """One ViserServer drawing every live session into its own clients' scenes."""

    def __init__(self, *, host: str, port: int, settings: Settings, pairing_ttl_s: float = PAIRING_TTL_S):
        self.settings = settings
        self.pairings = Pairings(ttl_s=pairing_ttl_s)
        self._lock = threading.Lock()
        self._views: dict[int, ClientView] = {}
        self._latest: dict[str, RaceSnapshot] = {}
        self.server = viser.ViserServer(host=host, port=port, verbose=False)
        self.server.on_client_connect(self._connect)
        self.server.on_client_disconnect(self._disconnect)

    @property
    def port(self) -> int:
        """The port Viser really got (it moves on to the next free one if asked for a taken one)."""
        return self.server.get_port()

    def pair(self, participant_id: str) -> str:
        """A pairing id for a Viser client that should show ``participant_id``'s race."""
        return self.pairings.issue(participant_id)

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
        with self._lock:
            self._latest[session.participant_id] = snapshot
        for view in self.views(session.participant_id):
            try:
                view.draw(snapshot)
            except Exception:  # a client that left mid-draw; the next tick draws the others
                log.exception("live view: drawing for client %s failed", view.client.client_id)

    def stop(self) -> None:
        """Stop the Viser server."""
        self.server.stop()

    # --- clients ------------------------------------------------------------------------------
    def _connect(self, client: viser.ClientHandle) -> None:
        path = _request_path(self.server, client.client_id)
        participant_id = self.pairings.claim(pairing_id_from_path(path), client.client_id)
        if participant_id is None:
            log.info("live view: client %s is not paired (path %r)", client.client_id, path)
            client.gui.add_markdown(UNPAIRED_NOTICE)
            client.scene.add_label("/notice", UNPAIRED_NOTICE, position=(0.0, 0.0, 0.0))
            return
        view = ClientView(client, participant_id=participant_id, settings=self.settings)
        with self._lock:
            self._views[client.client_id] = view
            latest = self._latest.get(participant_id)
        if latest is not None:
            view.draw(latest)
        log.info("live view: client %s follows %s", client.client_id, participant_id)

    def _disconnect(self, client: viser.ClientHandle) -> None:
        with self._lock:
            self._views.pop(client.client_id, None)
        self.pairings.release(client.client_id)


def _request_path(server: viser.ViserServer, client_id: int) -> str | None:
    """The path of the websocket request that opened ``client_id`` (e.g. ``/pair/<id>``).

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
    )

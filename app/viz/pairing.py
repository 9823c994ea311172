"""Pairing ids: how a Viser client says whose race it shows, without carrying the participant's token.

The participant page asks the server (with its token) for a pairing id and opens the Viser client
with a websocket path ``/pair/<id>``; the live view reads that path when the client connects. An id
is random, names one participant, and stays valid while a client uses it and for ``ttl_s`` after
it was issued or last used, so Viser's own reconnects keep working but an old link does not.
"""

from __future__ import annotations

import re
import secrets
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field

PAIRING_TTL_S = 600.0
"""How long an unused pairing id stays valid after it was issued or its last client left [s]."""

MAX_PAIRINGS_PER_PARTICIPANT = 4
"""Open pairing ids kept per participant; issuing another forgets the oldest unused one [-]."""

PAIR_PATH = re.compile(r"^/pair/([A-Za-z0-9_-]{16,64})/?$")
"""Websocket request path that carries a pairing id."""


def pairing_id_from_path(path: str | None) -> str | None:
    """The pairing id in a websocket request path ``/pair/<id>`` (query string ignored), or None."""
    if not path:
        return None
    match = PAIR_PATH.match(path.partition("?")[0])
    return match.group(1) if match else None


@dataclass
class Pairing:
    """One pairing id: whose it is, until when it may be claimed [s, monotonic], who holds it."""

    participant_id: str
    expires_at: float
    issued_at: float
    clients: set[int] = field(default_factory=set)
    role: str = "participant"
    """'participant' (the participant's own view) or 'observer' (the experimenter's)."""


class Pairings:
    """The open pairing ids of one live view (thread-safe: the HTTP app and Viser's threads use it)."""

    def __init__(self, *, ttl_s: float = PAIRING_TTL_S, clock: Callable[[], float] = time.monotonic):
        self.ttl_s = ttl_s
        self._clock = clock
        self._lock = threading.Lock()
        self._by_id: dict[str, Pairing] = {}

    def issue(self, participant_id: str, role: str = "participant") -> str:
        """A new pairing id for ``participant_id``, valid for ``ttl_s`` unless a client claims it."""
        now = self._clock()
        pairing_id = secrets.token_urlsafe(18)
        with self._lock:
            self._prune(now)
            own = sorted(
                (p.issued_at, key)
                for key, p in self._by_id.items()
                if p.participant_id == participant_id and not p.clients
            )
            for _, key in own[: max(0, len(own) - MAX_PAIRINGS_PER_PARTICIPANT + 1)]:
                del self._by_id[key]
            self._by_id[pairing_id] = Pairing(participant_id, now + self.ttl_s, now, role=role)
        return pairing_id

    def claim(self, pairing_id: str | None, client_id: int) -> str | None:
        """The participant a connecting client follows, or None for an unknown or expired id."""
        pairing = self.claim_pairing(pairing_id, client_id)
        return pairing.participant_id if pairing is not None else None

    def claim_pairing(self, pairing_id: str | None, client_id: int) -> Pairing | None:
        """The pairing (participant and role) a connecting client takes, or None."""
        if pairing_id is None:
            return None
        now = self._clock()
        with self._lock:
            pairing = self._by_id.get(pairing_id)
            if pairing is None or (not pairing.clients and now > pairing.expires_at):
                return None
            pairing.clients.add(client_id)
            return pairing

    def release(self, client_id: int) -> None:
        """A client left: its pairing stays valid for another ``ttl_s`` once no client holds it."""
        now = self._clock()
        with self._lock:
            for pairing in self._by_id.values():
                if client_id in pairing.clients:
                    pairing.clients.discard(client_id)
                    if not pairing.clients:
                        pairing.expires_at = now + self.ttl_s

    def __len__(self) -> int:
        with self._lock:
            return len(self._by_id)

    def _prune(self, now: float) -> None:
        for key in [k for k, p in self._by_id.items() if not p.clients and now > p.expires_at]:
            del self._by_id[key]

"""Pairing ids: how a 3D view's websocket says whose race it shows, without carrying a token.

The participant page asks the server (with its credential) for a pairing id, the experimenter's
dashboard likewise for an observer's; the Viser client then opens the server's websocket
``/view/ws/<id>`` (``app.server.routers.view_proxy``), which claims the id before anything reaches
the Viser process, and tells that process whose race to show by the path of its own loopback
connection, ``client_path`` (with the view process's secret, so that nothing else can name a
participant there).

- A *participant's* id stays valid while a client uses it and for ``ttl_s`` after it was issued
  or its last client left, so Viser's own reconnects keep working but an old link does not.
- An *observer's* id is used once: the first connection claims it, no other may, and it is gone
  when that connection ends; unused it expires after ``observer_ttl_s``.
"""

from __future__ import annotations

import hmac
import re
import secrets
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from urllib.parse import quote, unquote

PAIRING_TTL_S = 600.0
"""How long an unused participant's pairing id stays valid after it was issued or its last client
left [s]."""

OBSERVER_TTL_S = 60.0
"""How long an observer's pairing id may wait for its one connection [s]."""

MAX_PAIRINGS_PER_PARTICIPANT = 4
"""Open pairing ids kept per participant; issuing another forgets the oldest unused one [-]."""

PAIRING_ID = re.compile(r"^[A-Za-z0-9_-]{16,64}$")
"""What a pairing id looks like (``secrets.token_urlsafe(18)`` makes 24 such characters)."""

ROLES = ("participant", "observer")
"""Who a client is: the participant's own view or the experimenter's observer."""

CLIENT_PATH = re.compile(r"^/client/([A-Za-z0-9_-]{32,128})/(participant|observer)/([^/?]+)$")
"""Path of a proxied connection to the Viser process: /client/<secret>/<role>/<participant id>."""


def client_path(secret: str, role: str, participant_id: str) -> str:
    """The path the proxy opens on the Viser process for ``participant_id``'s race as ``role``."""
    return f"/client/{secret}/{role}/{quote(participant_id, safe='')}"


def client_from_path(path: str | None, secret: str) -> tuple[str, str] | None:
    """(role, participant id) of a connection whose path is ``client_path(secret, ...)``, else None
    (no secret or the wrong one: not a connection the server made)."""
    match = CLIENT_PATH.match((path or "").partition("?")[0])
    if match is None or not hmac.compare_digest(match.group(1), secret):
        return None
    return match.group(2), unquote(match.group(3))


@dataclass
class Pairing:
    """One pairing id: whose it is, until when it may be claimed [s, monotonic], who holds it."""

    participant_id: str
    expires_at: float
    issued_at: float
    clients: set[int] = field(default_factory=set)
    role: str = "participant"
    """'participant' (the participant's own view) or 'observer' (the experimenter's)."""
    used: bool = False
    """Whether a connection has claimed it (an observer's id then takes no other)."""


class Pairings:
    """The open pairing ids of the server's 3D views (thread-safe)."""

    def __init__(
        self,
        *,
        ttl_s: float = PAIRING_TTL_S,
        observer_ttl_s: float = OBSERVER_TTL_S,
        clock: Callable[[], float] = time.monotonic,
    ):
        self.ttl_s = ttl_s
        self.observer_ttl_s = observer_ttl_s
        self._clock = clock
        self._lock = threading.Lock()
        self._by_id: dict[str, Pairing] = {}

    def issue(self, participant_id: str, role: str = "participant") -> str:
        """A new pairing id for ``participant_id`` as ``role``, valid for ``ttl_s`` (an observer's
        for ``observer_ttl_s``) unless a client claims it."""
        if role not in ROLES:
            raise ValueError(f"role must be one of {', '.join(ROLES)}; got {role!r}")
        now = self._clock()
        pairing_id = secrets.token_urlsafe(18)
        ttl = self.observer_ttl_s if role == "observer" else self.ttl_s
        with self._lock:
            self._prune(now)
            own = sorted(
                (p.issued_at, key)
                for key, p in self._by_id.items()
                if p.participant_id == participant_id and p.role == role and not p.clients
            )
            for _, key in own[: max(0, len(own) - MAX_PAIRINGS_PER_PARTICIPANT + 1)]:
                del self._by_id[key]
            self._by_id[pairing_id] = Pairing(participant_id, now + ttl, now, role=role)
        return pairing_id

    def claim(self, pairing_id: str | None, client_id: int) -> str | None:
        """The participant a connecting client follows, or None for an unknown or expired id."""
        pairing = self.claim_pairing(pairing_id, client_id)
        return pairing.participant_id if pairing is not None else None

    def claim_pairing(self, pairing_id: str | None, client_id: int) -> Pairing | None:
        """The pairing (participant and role) a connecting client takes, or None (unknown,
        expired, or an observer's id already used)."""
        if pairing_id is None:
            return None
        now = self._clock()
        with self._lock:
            pairing = self._by_id.get(pairing_id)
            if pairing is None or (not pairing.clients and now > pairing.expires_at):
                return None
            if pairing.role == "observer" and pairing.used:
                return None
            pairing.used = True
            pairing.clients.add(client_id)
            return pairing

    def release(self, client_id: int) -> None:
        """A client left: a participant's pairing stays valid for another ``ttl_s`` once no client
        holds it; an observer's is gone."""
        now = self._clock()
        with self._lock:
            for key, pairing in list(self._by_id.items()):
                if client_id in pairing.clients:
                    pairing.clients.discard(client_id)
                    if pairing.clients:
                        continue
                    if pairing.role == "observer":
                        del self._by_id[key]
                    else:
                        pairing.expires_at = now + self.ttl_s

    def forget(self, participant_id: str) -> None:
        """Drop every pairing of ``participant_id`` (the participant was deleted)."""
        with self._lock:
            for key in [k for k, p in self._by_id.items() if p.participant_id == participant_id]:
                del self._by_id[key]

    def __len__(self) -> int:
        with self._lock:
            return len(self._by_id)

    def _prune(self, now: float) -> None:
        for key in [k for k, p in self._by_id.items() if not p.clients and now > p.expires_at]:
            del self._by_id[key]

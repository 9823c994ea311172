"""A participant's budgets: messages and bytes on their sockets, and how often a socket opens (token buckets)."""

from __future__ import annotations

import time
from dataclasses import dataclass, field

from app.live.protocol import BURST_BYTES, BURST_MESSAGES, MAX_BYTES_PER_S, MAX_MESSAGES_PER_S


@dataclass
class MessageBudget:
    """A token bucket: ``rate`` messages per second on average, up to ``burst`` at once.

    Shared by a participant's sockets. Counted on arrival at the server, so the backlog a stalled
    page sends at once after the stall passes (its budget filled meanwhile), while a flood is cut
    to ``rate``. rate [1/s], burst [-].
    """

    rate: float = MAX_MESSAGES_PER_S
    burst: float = BURST_MESSAGES
    tokens: float = BURST_MESSAGES
    byte_rate: float = MAX_BYTES_PER_S
    byte_burst: float = BURST_BYTES
    byte_tokens: float = BURST_BYTES
    at: float = field(default_factory=time.monotonic)
    dropped: int = 0
    """Messages refused so far [-]."""
    dropped_bytes: int = 0
    """Bytes of the messages refused so far [bytes]."""

    def take(self, now: float | None = None, size: int = 0) -> bool:
        """Spend one message of ``size`` bytes; False when either budget, messages or bytes, is
        empty (the message is dropped)."""
        now = time.monotonic() if now is None else now
        elapsed = now - self.at
        self.tokens = min(self.burst, self.tokens + elapsed * self.rate)
        self.byte_tokens = min(self.byte_burst, self.byte_tokens + elapsed * self.byte_rate)
        self.at = now
        if self.tokens >= 1.0 and self.byte_tokens >= size:
            self.tokens -= 1.0
            self.byte_tokens -= size
            return True
        self.dropped += 1
        self.dropped_bytes += size
        return False


OPENS_BURST = 6
"""Sockets a participant may open at once (reloads, a second tab, a reconnection) [-]."""
OPENS_PER_S = 0.5
"""Sockets a participant may open per second beyond the burst [1/s]: a page reconnects at most
every 5 s, while a client that opens a socket, sends a frame too big and opens the next would
otherwise cost the server a handshake, a token lookup and a takeover each time."""


@dataclass
class OpenBudget:
    """A token bucket of socket opens: ``burst`` at once, then ``rate`` per second [1/s]."""

    rate: float = OPENS_PER_S
    burst: float = OPENS_BURST
    tokens: float = OPENS_BURST
    at: float = field(default_factory=time.monotonic)
    refused: int = 0
    """Opens refused so far [-]."""

    def take(self, now: float | None = None) -> bool:
        """Spend one open; False (and counted) when the bucket is empty."""
        now = time.monotonic() if now is None else now
        self.tokens = min(self.burst, self.tokens + (now - self.at) * self.rate)
        self.at = now
        if self.tokens >= 1.0:
            self.tokens -= 1.0
            return True
        self.refused += 1
        return False

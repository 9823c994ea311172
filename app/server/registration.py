"""The rate limit of self-registration links: one token bucket per server (``AppState.registrations``)."""

from __future__ import annotations

import threading
import time


class RegistrationBudget:
    """At most ``per_minute`` registrations a minute once ``burst`` were used [1/min], [-]."""

    def __init__(self, per_minute: float = 60.0, burst: int = 30):
        self.rate_per_s = per_minute / 60.0
        self.burst = float(burst)
        self._tokens = float(burst)
        self._at = time.monotonic()
        self._lock = threading.Lock()

    def take(self) -> bool:
        """Whether one more registration (or resumption) may go ahead now."""
        with self._lock:
            now = time.monotonic()
            self._tokens = min(self.burst, self._tokens + (now - self._at) * self.rate_per_s)
            self._at = now
            if self._tokens < 1.0:
                return False
            self._tokens -= 1.0
            return True

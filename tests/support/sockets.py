"""The tests' websocket client: ``websockets.sync.client.connect`` with a handshake wait for a
loaded machine.

The library's default ``open_timeout`` (10 s, TCP + TLS + HTTP upgrade) is shorter than a busy
2-core CI machine sometimes needs while chromium renders in software in the other worker; a
refused handshake still fails at once (``InvalidStatus``), so the longer wait only matters when
the server is slow, never when it is wrong.
"""

from __future__ import annotations

import functools

from websockets.sync.client import connect as _connect

OPEN_TIMEOUT_S = 60.0
"""How long a test's client waits for the opening handshake [s]."""

connect = functools.partial(_connect, open_timeout=OPEN_TIMEOUT_S)

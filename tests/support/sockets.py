"""The tests' websocket clients: ``connect`` (``websockets.sync.client.connect``) with a handshake
wait for a loaded machine, and ``tls_connect`` (the asyncio client) for wss.

The library's default ``open_timeout`` (10 s, TCP + TLS + HTTP upgrade) is shorter than a busy
2-core CI machine sometimes needs while chromium renders in software in the other worker; a
refused handshake still fails at once (``InvalidStatus``), so the longer wait only matters when
the server is slow, never when it is wrong.

Over TLS the sync client is not safe: its reader thread sits in ``SSL_read`` while the calling
thread writes the upgrade request with ``SSL_write`` on the same OpenSSL session, which OpenSSL
does not allow. About one wss handshake in a hundred then never completed (the client blocked in
``sendall`` or waiting for a response the server never got, the server idle; reproduced by
repeating ``tests/server/test_tls.py`` in one process, seen with stack dumps). The asyncio client
drives its TLS session from one thread, so wss tests use ``tls_connect``.
"""

from __future__ import annotations

import functools

from websockets.asyncio.client import connect as _async_connect
from websockets.sync.client import connect as _connect

OPEN_TIMEOUT_S = 60.0
"""How long a test's client waits for the opening handshake [s]."""

connect = functools.partial(_connect, open_timeout=OPEN_TIMEOUT_S)

tls_connect = functools.partial(_async_connect, open_timeout=OPEN_TIMEOUT_S)
"""``websockets.asyncio.client.connect`` with the same wait: the client for wss."""

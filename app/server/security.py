"""What every HTTP answer of the server gets, before any router runs: body limits, security headers,
a same-origin ``playbackPath``, and log lines without tokens.

- ``BodyLimit``: a request body over ``MAX_BODY_BYTES`` is answered 413 before it is read (by its
  Content-Length) or as soon as the bytes received pass the limit (chunked bodies): nothing is
  parsed and no auth check runs first.
- ``SecurityHeaders``: Content-Security-Policy (scripts, styles, connections and frames from this
  server only, and ``frame-ancestors 'self'``), X-Frame-Options SAMEORIGIN, X-Content-Type-Options
  nosniff, Referrer-Policy no-referrer (a join link's token never leaves in a Referer) on every
  answer. Frames may also come from another host name on this server's port: the participant's
  3D view is loaded from another site of the same server (``static/js/viewhost.js``).
  ``/viser-client/`` (viser's one-file client build, which unpacks itself with inline scripts)
  gets a policy that allows its inline code but still loads from this server only, may be framed
  by a page on this server's port under another host name (so no X-Frame-Options), and its
  ``?playbackPath=`` must be a path on this server or a ``blob:`` URL of this server's origin
  (the dashboard's replays), 400 otherwise.
- ``redact_tokens``: a logging filter that replaces the value of every query parameter that
  authenticates (``AUTH_PARAMS``) in a log line (uvicorn's access log and websocket lines) by
  ``<redacted>``, judging the parameter's name as the server does, after URL decoding: ``?%74oken=``
  authenticates as ``?token=`` does and is redacted too.
"""

from __future__ import annotations

import logging
import re
from collections.abc import Sequence
from typing import Any
from urllib.parse import parse_qs, unquote_plus, urlsplit

MAX_BODY_BYTES = 256 * 1024
"""Largest request body the server reads [bytes]; the largest real one (a calibration) is < 4 KiB."""

AUTH_PARAMS = frozenset({"token"})
"""Query parameters that carry a credential (a join token or a page session's credential)."""

_PARAM = re.compile(r"(?P<key>[^=&?\s\"']+)=(?P<value>[^&\s\"']+)")

Scope = dict[str, Any]


def _policy(port: int | None, *, inline: bool) -> str:
    same_port = f" http://*:{port} https://*:{port}" if port else ""
    script = "'self' 'unsafe-inline' 'unsafe-eval' blob:" if inline else "'self'"
    style = "'self' 'unsafe-inline'"
    return "; ".join(
        [
            "default-src 'self'",
            f"script-src {script}",
            f"style-src {style}",
            "img-src 'self' data: blob:",
            "font-src 'self' data:",
            "connect-src 'self' data: blob: ws: wss:" if inline else "connect-src 'self' ws: wss:",
            "worker-src 'self' blob:",
            f"frame-src 'self'{same_port}",
            f"frame-ancestors 'self'{same_port}" if inline else "frame-ancestors 'self'",
            "base-uri 'none'",
            "form-action 'self'",
            "object-src 'none'",
        ]
    )


def same_origin_path(value: str, host: str | None = None) -> bool:
    """Whether ``value`` is a path on this server ('/...') or a ``blob:`` URL this server's pages
    made (``blob:http://HOST/...`` with HOST the request's Host), not another origin."""
    if value.startswith("blob:") and host:
        inner = urlsplit(value[5:])
        return inner.scheme in ("http", "https") and inner.netloc == host
    parts = urlsplit(value)
    return (
        not parts.scheme
        and not parts.netloc
        and value.startswith("/")
        and not value.startswith("//")
        and "\\" not in value
    )


async def _answer(send, status: int, text: str, headers: Sequence[tuple[bytes, bytes]] = ()) -> None:
    body = text.encode()
    await send(
        {
            "type": "http.response.start",
            "status": status,
            "headers": [
                (b"content-type", b"text/plain; charset=utf-8"),
                (b"content-length", str(len(body)).encode()),
                *headers,
            ],
        }
    )
    await send({"type": "http.response.body", "body": body})


class Guard:
    """ASGI middleware: body limit, security headers and the ``playbackPath`` rule (see the module)."""

    def __init__(self, app, *, max_body_bytes: int = MAX_BODY_BYTES):
        self.app = app
        self.max_body_bytes = max_body_bytes

    async def __call__(self, scope: Scope, receive, send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        path = scope.get("path", "")
        viser_client = path.startswith("/viser-client")
        server = scope.get("server") or (None, None)
        headers = [
            (b"content-security-policy", _policy(server[1], inline=viser_client).encode()),
            *([] if viser_client else [(b"x-frame-options", b"SAMEORIGIN")]),
            (b"x-content-type-options", b"nosniff"),
            (b"referrer-policy", b"no-referrer"),
        ]
        if viser_client:
            query = parse_qs(scope.get("query_string", b"").decode("latin-1"))
            host = dict(scope.get("headers", [])).get(b"host", b"").decode("latin-1") or None
            for value in query.get("playbackPath", []):
                if not same_origin_path(value, host):
                    await _answer(
                        send,
                        400,
                        "playbackPath must be a path on this server (/...) or its blob: URL",
                        headers,
                    )
                    return
        declared = dict(scope.get("headers", [])).get(b"content-length")
        if declared is not None and (not declared.isdigit() or int(declared) > self.max_body_bytes):
            await _answer(send, 413, f"request body over {self.max_body_bytes} bytes", headers)
            return
        received = 0
        started = rejected = False

        async def limited_receive():
            nonlocal received, rejected
            message = await receive()
            if message["type"] == "http.request":
                received += len(message.get("body", b""))
                if received > self.max_body_bytes and not started:  # a chunked body past the limit
                    rejected = True
                    await _answer(send, 413, f"request body over {self.max_body_bytes} bytes", headers)
                    return {"type": "http.disconnect"}
            return message

        async def secured_send(message):
            nonlocal started
            if rejected:  # the 413 went out; the app's own answer is dropped
                return
            if message["type"] == "http.response.start":
                started = True
                existing = {k.lower() for k, _ in message.get("headers", [])}
                message = {
                    **message,
                    "headers": [*message.get("headers", []), *(h for h in headers if h[0] not in existing)],
                }
            await send(message)

        try:
            await self.app(scope, limited_receive, secured_send)
        except Exception:
            if not rejected:
                raise


def _redact_param(match: re.Match) -> str:
    key = match["key"]
    if unquote_plus(key).strip().lower() in AUTH_PARAMS:
        return f"{key}=<redacted>"
    return match[0]


def redact(text: str) -> str:
    """``text`` with the value of every authenticating query parameter (``AUTH_PARAMS``, its name
    URL-decoded) replaced by ``<redacted>``."""
    return _PARAM.sub(_redact_param, text) if "=" in text else text


class RedactTokens(logging.Filter):
    """Redacts credentials (``redact``) in a record's message and arguments."""

    def filter(self, record: logging.LogRecord) -> bool:
        if record.args:
            record.args = tuple(redact(a) if isinstance(a, str) else a for a in record.args)
        if isinstance(record.msg, str):
            record.msg = redact(record.msg)
        return True


def redact_tokens() -> None:
    """Install ``RedactTokens`` on uvicorn's loggers and their handlers (idempotent)."""
    for name in ("uvicorn.access", "uvicorn.error", "uvicorn", "websockets"):
        logger = logging.getLogger(name)
        if not any(isinstance(f, RedactTokens) for f in logger.filters):
            logger.addFilter(RedactTokens())

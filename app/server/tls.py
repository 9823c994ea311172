"""The server's certificate: checked once at start, then handed to uvicorn (https and wss)."""

from __future__ import annotations

import ssl
from pathlib import Path


def check_tls(cert: Path, key: Path) -> None:
    """ValueError naming the problem unless ``cert`` and ``key`` are readable PEM files of one
    certificate and its private key (what uvicorn would otherwise report as a traceback)."""
    for option, path in (("--tls-cert", cert), ("--tls-key", key)):
        try:
            with open(path, "rb") as file:
                head = file.read(1 << 16)
        except OSError as error:
            raise ValueError(f"{option} {path}: cannot read it ({error.strerror})") from None
        if b"-----BEGIN " not in head:
            raise ValueError(f"{option} {path}: not a PEM file (no -----BEGIN line)")
    context = ssl.SSLContext(ssl.PROTOCOL_TLS_SERVER)
    try:
        context.load_cert_chain(cert, key)
    except ssl.SSLError as error:
        reason = error.reason or str(error)
        if "KEY_VALUES_MISMATCH" in str(error):
            raise ValueError(f"--tls-key {key} is not the private key of --tls-cert {cert}") from None
        raise ValueError(
            f"--tls-cert {cert} / --tls-key {key}: not a usable certificate and key ({reason})"
        ) from None


def uvicorn_tls_options(cert: Path | None, key: Path | None) -> dict:
    """uvicorn's options for the certificate (none without one)."""
    if cert is None or key is None:
        return {}
    return {"ssl_certfile": str(cert), "ssl_keyfile": str(key)}

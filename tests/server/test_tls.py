"""https and wss on the one port (``racelab serve --tls-cert FILE --tls-key FILE``), with a test CA
(trustme), a real uvicorn server and clients that trust that CA only.

What must hold: the pages, the race's socket and the proxied 3D view answer over TLS with the
certificate of the server's names; a client that does not trust the CA refuses the server; the
join links say https; a missing, unreadable or mismatched certificate or key stops the start with
one line naming it.
"""

from __future__ import annotations

import asyncio
import socket
import ssl
import subprocess
import sys
import time

import httpx
import pytest
import trustme
import viser

from app.bench.server_load import camera_report
from app.server.tls import check_tls
from tests.support.join_page import consent_answer
from tests.support.live import LiveServer, server_config
from tests.support.sockets import tls_connect

SERVER_NAME = "racelab-server.test"


@pytest.fixture(scope="module")
def ca() -> trustme.CA:
    return trustme.CA()


@pytest.fixture
def cert_files(ca, tmp_path):
    """(certificate chain, key) files of the server's names, issued by the test CA."""
    cert = ca.issue_cert(SERVER_NAME, "racelab-view.test", "127.0.0.1")
    chain, key = tmp_path / "server.pem", tmp_path / "server.key"
    cert.private_key_pem.write_to_path(key)
    chain.write_bytes(b"".join(blob.bytes() for blob in cert.cert_chain_pems))
    return chain, key


def only_test_ca(ca) -> ssl.SSLContext:
    """A client context that trusts the test CA and nothing else (it checks names, too)."""
    context = ssl.SSLContext(ssl.PROTOCOL_TLS_CLIENT)
    context.load_verify_locations(cadata=ca.cert_pem.bytes().decode())
    return context


def test_pages_socket_and_view_over_tls_on_one_port(ca, cert_files, tmp_path):
    chain, key = cert_files
    config = server_config(tmp_path, viser=True, tls_cert=chain, tls_key=key)
    with LiveServer(config) as server:
        base = f"https://127.0.0.1:{config.port}"
        context = only_test_ca(ca)
        auth = {"Authorization": f"Bearer {server.token}"}
        with httpx.Client(base_url=base, verify=context, headers=auth, timeout=30) as http:
            assert http.get("/health").status_code == 200
            info = http.get("/api/dashboard/server").json()
            assert info["public_url"] == f"https://127.0.0.1:{config.port}"
        # the certificate is the server's name's, checked against the test CA only
        with context.wrap_socket(
            socket.create_connection(("127.0.0.1", config.port)), server_hostname=SERVER_NAME
        ) as tls:
            names = [value for kind, value in tls.getpeercert()["subjectAltName"] if kind == "DNS"]
            assert SERVER_NAME in names and tls.version() in ("TLSv1.2", "TLSv1.3")
        # a client with the system's CAs only (not the test CA) refuses this server
        with pytest.raises(httpx.ConnectError, match="CERTIFICATE_VERIFY_FAILED"):
            httpx.get(f"{base}/health", verify=ssl.create_default_context(), timeout=30)
        with pytest.raises(httpx.TransportError):  # plain http on the TLS port gets no answer
            httpx.get(f"http://127.0.0.1:{config.port}/health", timeout=30).raise_for_status()
        # the race's socket and the 3D view, both wss on the same port
        made = create_participant_tls(base, context, server.token, "tls01")
        with httpx.Client(base_url=base, verify=context, timeout=30) as http:
            mine = {"Authorization": f"Bearer {made['token']}"}
            http.post(
                "/api/me/consent", json=consent_answer(http, headers=mine), headers=mine
            ).raise_for_status()
            path = http.post("/api/me/view", headers=mine).json()["path"]
        wss = f"wss://127.0.0.1:{config.port}"
        race_url = f"{wss}/ws?token={made['token']}"
        asyncio.run(_race_then_view_over_wss(race_url, f"{wss}{path}", context, server))


async def _race_then_view_over_wss(
    race_url: str, view_url: str, context: ssl.SSLContext, server: LiveServer
) -> None:
    """The race's first state, then a view frame, each over wss (tests/support/sockets.py: why the
    asyncio client); the view stays open until the server counts its client."""
    async with tls_connect(race_url, ssl=context, server_hostname=SERVER_NAME) as race:
        assert '"type"' in await asyncio.wait_for(race.recv(), 30)  # the first state message
    async with tls_connect(
        view_url,
        ssl=context,
        server_hostname=SERVER_NAME,
        subprotocols=[f"viser-v{viser.__version__}"],  # type: ignore[list-item]
        max_size=None,
    ) as view:
        await view.send(camera_report())
        assert isinstance(await asyncio.wait_for(view.recv(), 30), bytes)
        deadline = time.monotonic() + 30
        while server.state.viz.clients("tls01") != 1:
            assert time.monotonic() < deadline, "the server never counted the view over wss"
            await asyncio.sleep(0.05)


def create_participant_tls(base: str, context: ssl.SSLContext, token: str, pid: str) -> dict:
    with httpx.Client(base_url=base, verify=context, timeout=30) as http:
        made = http.post(
            "/api/participants",
            json={"id": pid, "practice": 0, "trials_per_controller": 1},
            headers={"Authorization": f"Bearer {token}"},
        )
    made.raise_for_status()
    return made.json()


def test_a_bad_certificate_or_key_is_named(ca, cert_files, tmp_path):
    chain, key = cert_files
    check_tls(chain, key)  # the good pair passes
    other_key = tmp_path / "other.key"
    ca.issue_cert("elsewhere.test").private_key_pem.write_to_path(other_key)
    with pytest.raises(ValueError, match=r"--tls-key .*other.key is not the private key of --tls-cert"):
        check_tls(chain, other_key)
    with pytest.raises(ValueError, match=r"--tls-cert .*missing.pem: cannot read it \(No such file"):
        check_tls(tmp_path / "missing.pem", key)
    text = tmp_path / "notes.txt"
    text.write_text("not a certificate\n")
    with pytest.raises(ValueError, match=r"--tls-key .*notes.txt: not a PEM file"):
        check_tls(chain, text)
    with pytest.raises(ValueError, match=r"--tls-cert .*server.key / --tls-key .*: not a usable"):
        check_tls(key, key)  # a key where the certificate belongs


def serve(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "app.cli", "serve", "--no-viser", *args],
        capture_output=True,
        text=True,
        timeout=120,
    )


def test_serve_refuses_half_a_tls_setting_and_a_mismatched_pair_in_one_line(ca, cert_files, tmp_path):
    chain, key = cert_files
    db = str(tmp_path / "never.db")
    for args in (("--tls-cert", str(chain)), ("--tls-key", str(key))):
        done = serve("--db", db, *args)
        assert done.returncode == 2
        assert done.stderr.strip().splitlines() == [
            "racelab serve: error: --tls-cert and --tls-key go together: give both (https) or neither (http)"
        ]
    other_key = tmp_path / "other.key"
    ca.issue_cert("elsewhere.test").private_key_pem.write_to_path(other_key)
    done = serve("--db", db, "--tls-cert", str(chain), "--tls-key", str(other_key))
    assert done.returncode == 2 and len(done.stderr.strip().splitlines()) == 1
    assert "is not the private key of --tls-cert" in done.stderr and "Traceback" not in done.stderr
    assert not (tmp_path / "never.db").exists()  # nothing made before the check

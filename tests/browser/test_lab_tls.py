"""A lab of three PCs over https (``tests.support.lab_network``): the server in one network
namespace, the participant's chromium on this machine, the experimenter's chromium in another
namespace; a certificate for the server's names from a test CA (trustme).

What must hold: the participant races over https with the 3D view through the server's one port
(wss, from the view's host name), the experimenter watches the race from the dashboard's observer
on the other PC, the stored trial is the race's; neither PC reaches the Viser port.
"""

from __future__ import annotations

import base64
import hashlib
import socket
import sqlite3
import ssl
import subprocess
import sys
from urllib.parse import unquote

import httpx
import pytest
import trustme
from cryptography import x509
from cryptography.hazmat.primitives.serialization import Encoding, PublicFormat

from app.serve_process import new_database
from tests.browser.test_observer import PLANS
from tests.browser.test_race_view import IN_FRAME, keyboard_to_race, viser_frame
from tests.support.browser import CHROMIUM, CHROMIUM_ARGS, artifact
from tests.support.join_page import wait_for, wait_phase
from tests.support.lab_network import LabNetwork, unavailable

SERVER_NAME = "racelab-server.test"
VIEW_NAME = "racelab-view.test"
PORT = 8443
VISER_PORT = 8080


def spki_pin(cert_pem: bytes) -> str:
    """base64 of the SHA-256 of the certificate's public key (chromium's SPKI pin)."""
    key = x509.load_pem_x509_certificate(cert_pem).public_key()
    return base64.b64encode(
        hashlib.sha256(key.public_bytes(Encoding.DER, PublicFormat.SubjectPublicKeyInfo)).digest()
    ).decode()


def chromium_args(server_address: str, pin: str) -> list[str]:
    """A lab PC's chromium: the server's names resolve to its address (the lab's DNS), and it
    trusts the server's key (no NSS tools here to give it the CA: the pin still checks the key)."""
    return [
        *CHROMIUM_ARGS,
        f"--host-resolver-rules=MAP {SERVER_NAME} {server_address}, MAP {VIEW_NAME} {server_address}",
        f"--ignore-certificate-errors-spki-list={pin}",
    ]


@pytest.fixture
def lab(tmp_path):
    reason = unavailable()
    if reason:
        pytest.skip(reason)
    ca = trustme.CA()
    cert = ca.issue_cert(SERVER_NAME, VIEW_NAME)
    chain, key = tmp_path / "server.pem", tmp_path / "server.key"
    cert.private_key_pem.write_to_path(key)
    chain.write_bytes(b"".join(blob.bytes() for blob in cert.cert_chain_pems))
    db = tmp_path / "lab.db"
    token = new_database(db)
    with LabNetwork(200 + (abs(hash(tmp_path)) % 50)) as network:
        command = [sys.executable, "-m", "app.cli", "serve", "--host", "0.0.0.0", "--port", str(PORT)]
        command += [
            "--viser-port",
            str(VISER_PORT),
            "--db",
            str(db),
            "--tls-cert",
            str(chain),
            "--tls-key",
            str(key),
        ]
        command += [
            "--view-host",
            VIEW_NAME,
            "--public-url",
            f"https://{SERVER_NAME}:{PORT}",
            "--countdown",
            "0.5",
        ]
        command += ["--set", "trial.duration_s=15"]
        log = (tmp_path / "server.log").open("w")
        server = subprocess.Popen(network.on_server(command), stdout=log, stderr=log)
        verify = ssl.SSLContext(ssl.PROTOCOL_TLS_CLIENT)  # trusts the test CA only, checks names
        ca.configure_trust(verify)
        base = f"https://{network.server_for_participant}:{PORT}"
        sni = {"sni_hostname": SERVER_NAME}

        def health() -> bool:
            if server.poll() is not None:
                raise RuntimeError((tmp_path / "server.log").read_text()[-800:])
            try:
                return (
                    httpx.Client(verify=verify, timeout=2).get(f"{base}/health", extensions=sni).status_code
                    == 200
                )
            except httpx.TransportError:
                return False

        try:
            wait_for(health, timeout=90, what="the server over https")
            yield network, base, verify, sni, token, cert.cert_chain_pems[0].bytes(), db
        finally:
            server.terminate()
            server.wait(timeout=30)
            log.close()


def test_a_race_over_https_between_the_lab_s_three_pcs(lab, tmp_path):
    from playwright.sync_api import sync_playwright

    network, base, verify, sni, token, cert_pem, db = lab
    with httpx.Client(base_url=base, verify=verify, timeout=30) as http:
        auth = {"Authorization": f"Bearer {token}"}
        made = http.post(
            "/api/participants",
            json={"id": "lab01", "practice": 0, "trials_per_controller": 1},
            headers=auth,
            extensions=sni,
        )
        assert made.status_code in (200, 201), made.text
        join = (
            http.get("/api/dashboard/server", headers=auth, extensions=sni).json()["public_url"]
            + made.json()["join_url"]
        )
    assert join.startswith(f"https://{SERVER_NAME}:{PORT}/join?token=")
    # neither PC reaches the Viser port: it listens on the server's loopback only
    for port, reachable in ((VISER_PORT, False), (PORT, True)):
        with socket.socket() as probe:
            probe.settimeout(10)
            assert (probe.connect_ex((network.server_for_participant, port)) == 0) is reachable, port
    pin = spki_pin(cert_pem)
    with sync_playwright() as playwright:
        participant_pc = playwright.chromium.launch(
            executable_path=CHROMIUM, args=chromium_args(network.server_for_participant, pin)
        )
        experimenter_pc = playwright.chromium.launch(
            executable_path=str(network.chromium_on_experimenter(tmp_path)),
            args=chromium_args(network.server_for_experimenter, pin),
        )
        page = participant_pc.new_page(viewport={"width": 960, "height": 600})
        page.errors = []
        page.on("pageerror", lambda error: page.errors.append(str(error)))
        page.goto(join)
        keyboard_to_race(page)
        wait_phase(page, "ready", trial=1, timeout=60)
        frame = viser_frame(page, timeout=90)
        view = f"https://{VIEW_NAME}:{PORT}/viser-client/?websocket=wss://{VIEW_NAME}:{PORT}/view/ws/"
        assert unquote(frame.url).startswith(view)  # from the other site, through the one port
        assert frame.evaluate(IN_FRAME, "/race/opponent")
        # the experimenter logs in on the other PC and watches in 3D
        dashboard = experimenter_pc.new_page(viewport={"width": 1280, "height": 800})
        dashboard.goto(f"https://{SERVER_NAME}:{PORT}/dashboard")
        dashboard.fill("#token-input", token)
        dashboard.click("#login-form button")
        dashboard.wait_for_selector("#tab-participants:not([hidden])")
        dashboard.click("#tabs [data-tab=live]")
        watch = '[data-session="lab01"] [data-action="watch"]'
        dashboard.wait_for_selector(watch, timeout=60_000)
        with dashboard.expect_popup() as popup:
            dashboard.click(watch)
        observer = popup.value
        wait_for(
            lambda: observer.url.startswith(f"https://{SERVER_NAME}:{PORT}/viser-client/"),
            timeout=60,
            page=observer,
            what="the observer's page",
            message=lambda: f"{observer.url}; {dashboard.get_attribute(watch, 'data-url')}",
        )
        wait_for(
            lambda: observer.evaluate(IN_FRAME, "/race/opponent"), timeout=90, what="the observer's scene"
        )
        page.keyboard.down("ArrowUp")
        page.keyboard.press("Enter")
        wait_phase(page, "running", trial=1, timeout=60)
        wait_for(lambda: observer.evaluate(PLANS), timeout=30, what="the observer's plans over wss")
        assert page.evaluate("() => window.__racelab.state.phase") == "running"
        page.screenshot(path=str(artifact("lab_tls_participant.png")))
        observer.screenshot(path=str(artifact("lab_tls_observer.png")))
        dashboard.screenshot(path=str(artifact("lab_tls_dashboard.png")))
        page.keyboard.up("ArrowUp")
        # the observer's link is used: opened again on the experimenter's PC (while the race goes
        # on) it gets no view
        link = dashboard.get_attribute(watch, "data-url")
        observer.close()
        again = experimenter_pc.new_page(viewport={"width": 640, "height": 400})
        said: list[str] = []
        again.on("console", lambda message: said.append(message.text))
        again.goto(link)
        wait_for(
            lambda: any(line.startswith("Disconnected!") for line in said),
            timeout=60,
            page=again,
            what="the used link's websocket refused",
        )
        assert not any(line.startswith("Connected!") for line in said), said
        again.screenshot(path=str(artifact("lab_tls_observer_link_used.png")))
        again.close()
        wait_for(
            lambda: _trial_status(db) not in (None, "running"), timeout=120, what="the trial to be stored"
        )
        assert page.errors == []
        participant_pc.close()
        experimenter_pc.close()
    assert _trial_status(db) in ("finished", "aborted", "invalid")


def _trial_status(db) -> str | None:
    with sqlite3.connect(f"file:{db}?mode=ro", uri=True) as conn:
        row = conn.execute(
            "select status from trials where participant_id = 'lab01' order by id limit 1"
        ).fetchone()
    return row[0] if row else None

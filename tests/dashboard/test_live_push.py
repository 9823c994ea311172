"""The dashboard's Live tab pushed over a socket: the token first, every change at once, a
heartbeat; and in chromium, a server that stops shows as unreachable (cards stale, controls off)
until it is back."""

from __future__ import annotations

import asyncio
import json
import time

import httpx
import pytest
import websockets

from app.serve_process import new_database, start_server_process, stop_server_process
from tests.dashboard.test_dashboard_browser import log_in, page  # noqa: F401 - the page fixture
from tests.support.browser import artifact
from tests.support.join_page import create_participant
from tests.support.live import free_port, give_consent
from tests.support.sockets import connect


def live_url(server) -> str:
    return server.ws.replace("/ws", "/api/dashboard/live/socket")


def test_the_live_socket_refuses_a_wrong_token(live_server):
    async def refused(first: str) -> int | None:
        async with websockets.connect(live_url(live_server)) as ws:
            await ws.send(first)
            try:
                await asyncio.wait_for(ws.recv(), timeout=10)
            except websockets.ConnectionClosed as closed:
                return closed.rcvd.code if closed.rcvd else None
        return None

    assert asyncio.run(refused(json.dumps({"token": "not-it"}))) == 4403
    assert asyncio.run(refused("token")) == 4403  # not JSON: refused the same way


def test_the_live_socket_pushes_what_the_api_answers_and_each_change(live_server):
    with connect(live_url(live_server)) as live:
        live.send(json.dumps({"token": live_server.token}))
        first = json.loads(live.recv(timeout=10))
        with live_server.client() as http:
            polled = http.get("/api/dashboard/live").json()
        assert first.keys() == polled.keys() and first["sessions"] == polled["sessions"] == []

        # a participant connects: their card arrives without being asked for
        token = give_consent(
            live_server.http,
            create_participant(live_server, "q1", practice=0, trials_per_controller=1)["token"],
        )
        with connect(f"{live_server.ws}?token={token}"):
            started = time.monotonic()
            while True:
                message = json.loads(live.recv(timeout=10))
                if message["sessions"]:
                    break
            assert time.monotonic() - started < 2.0
            assert message["sessions"][0]["participant_id"] == "q1"
            # nothing changes: a heartbeat all the same, at least every 2 s
            beats = [time.monotonic()]
            for _ in range(2):
                live.recv(timeout=5)
                beats.append(time.monotonic())
            assert max(b - a for a, b in zip(beats, beats[1:], strict=False)) < 3.0


@pytest.mark.timeout(240)
def test_a_stopped_server_shows_as_unreachable_then_live_again(page, tmp_path):  # noqa: F811
    db, port = tmp_path / "racelab.db", free_port()
    token = new_database(db)
    options = ("--no-viser", "--clock", "simulated")
    server = start_server_process(db, port, *options)

    class Served:
        http = f"http://127.0.0.1:{port}"
        ws = f"ws://127.0.0.1:{port}/ws"

    Served.token = token
    try:
        with httpx.Client(base_url=Served.http, headers={"Authorization": f"Bearer {token}"}) as http:
            created = http.post(
                "/api/participants", json={"id": "d1", "practice": 0, "trials_per_controller": 1}
            )
        participant = give_consent(Served.http, created.json()["token"])
        log_in(page, Served)
        page.click("#tabs [data-tab=live]")
        with connect(f"{Served.ws}?token={participant}"):
            page.wait_for_selector("[data-session=d1][data-phase=ready]")
            page.wait_for_selector("#live-updated[data-state=live]")
            assert page.locator("[data-session=d1] [data-action=pause]").is_disabled()  # not racing
            stop_server_process(server)
        page.wait_for_selector("#live-updated[data-state=unreachable]", timeout=15_000)
        assert page.get_attribute("#live-sessions", "data-stale") == "1"
        buttons = page.locator("[data-session=d1] button")
        assert buttons.count() > 0
        assert all(buttons.nth(i).is_disabled() for i in range(buttons.count()))
        assert "server unreachable since" in page.text_content("#live-updated")
        page.screenshot(path=artifact("dashboard-live-unreachable.png"), full_page=True)

        server = start_server_process(db, port, *options)  # the same database and port
        page.wait_for_selector("#live-updated[data-state=live]", timeout=30_000)
        assert page.get_attribute("#live-sessions", "data-stale") == "0"
        page.screenshot(path=artifact("dashboard-live-back.png"), full_page=True)
    finally:
        stop_server_process(server)

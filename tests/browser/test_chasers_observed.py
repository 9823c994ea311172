"""What the experimenter sees of a race against several chasers: the Live card's top view with every
robot and the ego's belief and P_c per chaser; the observer's Viser view with every robot, a readout
per chaser and, on request, the ego's reference against each chaser."""

from __future__ import annotations

import json
import threading

import pytest
from websockets.sync.client import connect

from tests.browser.test_live_view import open_viser
from tests.browser.test_race_view import IN_FRAME
from tests.support.browser import artifact
from tests.support.dashboard_page import dashboard_page, log_in
from tests.support.join_page import wait_for, wait_race_time
from tests.support.live import give_consent


def shown(page, name: str) -> bool:
    """Whether the Viser scene on ``page`` has node ``name`` and shows it."""
    node = page.evaluate(IN_FRAME, name)
    return bool(node and node["visible"])


def drive(url: str, stop: threading.Event) -> threading.Thread:
    """A participant's page as a plain WebSocket client: Start, then full throttle at every state."""

    def run() -> None:
        with connect(url) as ws:
            ws.recv(timeout=30)
            ws.send(json.dumps({"type": "start"}))
            seq = 0
            while not stop.is_set():
                try:
                    state = json.loads(ws.recv(timeout=0.2))
                except TimeoutError:
                    state = {"phase": "running"}  # paused: the page keeps sending
                if state.get("phase") in ("countdown", "running"):
                    seq += 1
                    values = {"steering": 0.0, "throttle": 1.0, "brake": 0.0}
                    ws.send(json.dumps({"type": "input", "seq": seq, "t_client": seq * 16.7, **values}))

    thread = threading.Thread(target=run, daemon=True)
    thread.start()
    return thread


def test_the_experimenter_sees_every_chaser_and_the_egos_model_of_each(browser, live_server_factory):
    server = live_server_factory(viser=True, tick_pause_ms=20.0)
    with server.client() as http:
        made = http.post(
            "/api/participants",
            json={"id": "obs01", "practice": 0, "trials_per_controller": 1, "race": "human+level1+level2"},
        ).json()
    stop = threading.Event()
    driver = drive(f"{server.ws}?token={give_consent(server.http, made['token'])}", stop)
    try:
        wait_race_time(server, "obs01", 2.0)  # the ego has decided a few times
        with server.client() as http:
            assert http.post("/api/sessions/obs01/pause").status_code == 200  # hold the race still
            path = http.post("/api/sessions/obs01/observe").json()["path"]
        session = server.state.sessions.sessions["obs01"]
        decision = session.last_decision
        assert len(decision.rivals) == 3

        with dashboard_page(browser) as page:
            log_in(page, server)
            page.click("#tabs [data-tab=live]")
            card = page.locator("[data-session=obs01]")
            card.locator("[data-role=rivals]").wait_for()
            for role in ("ego", "opponent", "chaser-2", "chaser-3"):
                assert card.locator(f"svg rect[data-role={role}]").count() == 1, role
            grids = card.locator("[data-role=rivals] [data-chaser]")
            assert grids.count() == 3
            for i, part in enumerate(decision.rivals):  # the ego's model of each chaser, as it decided
                grid = card.locator(f"[data-role=rivals] [data-chaser='{i + 1}']")
                belief = [float(grid.locator(f"[data-belief='{k}']").text_content()) for k in range(3)]
                assert belief == pytest.approx([round(p, 2) for p in part.belief.tolist()], abs=0.006)
                assert float(grid.locator("[data-potential]").text_content()) == pytest.approx(
                    part.potential, abs=0.006
                )
            assert card.locator("text=the most threatening").count() == 1
            page.screenshot(path=str(artifact("dashboard-live-chasers.png")), full_page=True)

        viewer = open_viser(browser, server, path)
        for name in ("/race/chasers/1", "/race/chasers/2", "/race/opponent"):
            wait_for(lambda name=name: shown(viewer, name), what=name)
        assert not shown(viewer, "/race/rival_references/0")  # only on request
        viewer.get_by_text("Ego's reference against each chaser").click()
        for i in range(3):
            wait_for(
                lambda i=i: shown(viewer, f"/race/rival_references/{i}"), what=f"the reference against {i}"
            )
        wait_for(
            lambda: "chaser 3 (another chaser)" in viewer.inner_text("body"), what="the readout per chaser"
        )
        viewer.screenshot(path=str(artifact("observer-chasers.png")))
        viewer.close()
    finally:
        stop.set()
        with server.client() as http:
            http.post("/api/sessions/obs01/abort")
        driver.join(10)

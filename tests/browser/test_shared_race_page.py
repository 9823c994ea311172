"""A shared race in chromium: a participant's page waits for the other participant, races with
them (every robot on the top view), and the dashboard's Live tab makes and cancels races."""

from __future__ import annotations

import json
import sqlite3
import threading

from websockets.sync.client import connect

from tests.browser.test_chased_race_view import COLOURS, PIXELS
from tests.browser.test_race_view import keyboard_to_race
from tests.support.browser import artifact
from tests.support.dashboard_page import dashboard_page, log_in
from tests.support.join_page import open_page, wait_for, wait_phase
from tests.support.live import give_consent

FAST = {"tick_pause_ms": 20.0, "settings_overrides": ["trial.duration_s=3"]}
LARGE_MAP = PIXELS.replace('getElementById("minimap")', 'getElementById("minimap-large")')


def other_participant(url: str, go: threading.Event, log: list[dict]) -> threading.Thread:
    """The second participant's page, a plain WebSocket client: Start once ``go`` is set, then full
    throttle at every countdown and running state, until it is back to its own plan."""

    def run() -> None:
        with connect(url) as ws:
            log.append(json.loads(ws.recv(timeout=30)))
            go.wait(30)
            ws.send(json.dumps({"type": "start"}))
            seq = 0
            while True:
                state = json.loads(ws.recv(timeout=30))
                log.append(state)
                if state["phase"] in ("countdown", "running"):
                    seq += 1
                    values = {"steering": 0.0, "throttle": 1.0, "brake": 0.0}
                    ws.send(json.dumps({"type": "input", "seq": seq, "t_client": seq * 16.7, **values}))
                if (
                    state["phase"] == "ready"
                    and not state["shared"]
                    and any(s["phase"] == "finished" for s in log)
                ):
                    return

    thread = threading.Thread(target=run, daemon=True)
    thread.start()
    return thread


def test_a_page_waits_for_the_other_participant_then_races_with_them(browser, live_server_factory):
    server = live_server_factory(**FAST)
    with server.client() as http:
        made = [
            http.post("/api/participants", json={"id": pid, "practice": 0, "trials_per_controller": 1}).json()
            for pid in ("s01", "s02")
        ]
    page = open_page(browser, server.http + made[0]["join_url"], fake_gamepad=False)
    keyboard_to_race(page)
    wait_phase(page, "ready", trial=1)
    go, log = threading.Event(), []
    other = other_participant(f"{server.ws}?token={give_consent(server.http, made[1]['token'])}", go, log)
    wait_for(lambda: log, what="the other participant's socket")
    with server.client() as http:
        # the page's participant last: the top view shows 2 m behind their robot and 8 m ahead
        answer = http.post("/api/races", json={"participants": ["s02", "s01"], "race": "human+level1+human"})
    assert answer.status_code == 201, answer.text
    wait_for(lambda: "A race together" in page.inner_text("#overlay-title"), what="the shared race's screen")
    page.keyboard.down("ArrowUp")
    page.keyboard.press("Enter")
    wait_for(lambda: "Waiting for 1 other participant" in page.inner_text("#overlay-text"), what="the wait")
    assert page.is_hidden("#start")
    counts = {n: page.evaluate(LARGE_MAP, list(v)) for n, v in COLOURS.items()}
    assert all(n > 20 for n in counts.values()), counts  # the ego, you, the level-1 and the other person
    page.screenshot(path=str(artifact("shared_race_waiting.png")))
    go.set()
    wait_for(lambda: any(s["phase"] == "running" for s in log), what="the race")
    other.join(60)
    assert not other.is_alive()
    wait_for(lambda: "Trial 1 of 2" in page.inner_text("#overlay-title"), what="back to the plan")
    page.keyboard.up("ArrowUp")
    db = sqlite3.connect(server.config.db)
    rows = db.execute("SELECT participant_id, kind FROM trial_chasers ORDER BY chaser").fetchall()
    assert rows == [("s02", "human"), (None, "level1"), ("s01", "human")]
    throttles = db.execute("SELECT DISTINCT participant_id FROM inputs WHERE throttle = 1.0").fetchall()
    assert sorted(throttles) == [("s01",), ("s02",)]  # each one's own input, stored as theirs
    # another shared race, called off by the experimenter before it starts: the page says so
    with server.client() as http:
        again = http.post("/api/races", json={"participants": ["s01", "s02"], "race": "human+human"}).json()
        wait_for(lambda: "A race together" in page.inner_text("#overlay-title"), what="the second race")
        assert http.delete(f"/api/races/{again['id']}").status_code == 200
    wait_for(
        lambda: (
            "The race together was stopped (cancelled by the experimenter); your own races go on."
            in page.inner_text("#overlay-text")
        ),
        what="the called-off note",
    )
    assert page.errors == []


def test_the_experimenter_makes_and_cancels_a_shared_race_in_the_live_tab(browser, live_server_factory):
    server = live_server_factory()
    with server.client() as http:
        for pid in ("d01", "d02"):
            made = http.post("/api/participants", json={"id": pid, "practice": 0, "trials_per_controller": 1})
            give_consent(server.http, made.json()["token"])
    with dashboard_page(browser) as page:
        log_in(page, server)
        page.click("#tabs [data-tab=live]")
        page.fill("#new-race [name=participants]", "d01, nobody")
        page.fill("#new-race [name=race]", "human+human")
        page.click("#new-race button[type=submit]")
        page.wait_for_selector("#race-error:has-text(\"no participant 'nobody'\")")
        page.fill("#new-race [name=participants]", "d01, d02")
        page.fill("#new-race [name=race]", "human+human+greedy")
        page.click("#new-race button[type=submit]")
        row = page.locator("#races-table tr[data-race='1']")
        row.wait_for()
        assert row.locator("[data-role=members]").text_content() == (
            "d01 (chaser 1): not connected; d02 (chaser 2): not connected"
        )
        page.screenshot(path=str(artifact("dashboard-shared-race.png")), full_page=True)
        row.locator("[data-cancel-race]").click()
        row.wait_for(state="detached")
        assert server.state.sessions.races == {} and page.errors == []

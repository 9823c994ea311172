"""A participant drives after a reload, a new tab, a new browser and a server restart, with no
stale tick; a second tab takes over from the first; the join token leaves the address bar; a
device chosen in another tab never silently replaces a saved calibration. Real clock (5 Hz),
Debian's chromium, a real uvicorn server."""

from __future__ import annotations

import json

import httpx

from tests.browser.test_race_view import keyboard_to_race
from tests.server.test_participant_api import GAMEPAD
from tests.support.join_page import (
    agree,
    create_participant,
    decline,
    open_page,
    participant_row,
    trials_of,
    wait_for,
    wait_phase,
)
from tests.support.live import LiveServer

SHORT = {"clock": "real", "countdown_s": 0.4, "result_s": 0.2, "settings_overrides": ["trial.duration_s=2"]}
"""2 s races (10 steps) at the real 5 Hz."""


class ContextPages:
    """A browser context where ``open_page`` wants a browser: its pages get the asked viewport."""

    def __init__(self, context):
        self.context = context

    def new_page(self, viewport: dict):
        page = self.context.new_page()
        page.set_viewport_size(viewport)
        return page


def keyboard_check(page) -> None:
    """The input check of a page that opens after consent: the keys, then on to the races."""
    page.wait_for_selector("#screen-check:not([hidden])")
    for key in ("ArrowLeft", "ArrowRight", "ArrowUp", "ArrowDown"):
        page.keyboard.press(key)
    page.click("#check-keyboard-continue")
    page.wait_for_selector("#screen-race:not([hidden])")


def race(page, server, pid: str, trial: int) -> dict:
    """Race plan item ``trial`` with the throttle held; the stored trial's input health."""
    wait_phase(page, "ready", trial=trial, timeout=60)
    done = len(trials_of(server, pid))
    page.keyboard.down("ArrowUp")
    page.keyboard.press("Enter")
    wait_for(
        lambda: len([t for t in trials_of(server, pid) if t["status"] != "running"]) > done,
        timeout=60,
        what="the race",
    )
    page.keyboard.up("ArrowUp")
    stored = trials_of(server, pid)[-1]
    assert stored["status"] == "finished", (stored["status"], stored["abort_reason"])
    return participant_health(stored)


def participant_health(trial) -> dict:
    return json.loads(trial["input_health"])


def test_reload_new_tab_new_browser_and_restart_each_drive_with_no_stale_tick(browser, live_server_factory):
    server = live_server_factory(**SHORT)
    made = create_participant(server, "tabs01", practice=0, trials_per_controller=3)
    link = server.http + made["join_url"]
    page = open_page(browser, link, fake_gamepad=False)
    keyboard_to_race(page)
    assert "token" not in page.url  # traded for a session credential, and out of the address bar
    health = [race(page, server, "tabs01", 1)]

    page.reload()  # the same tab: its credential, a new connection
    keyboard_check(page)
    assert "token" not in page.url
    health.append(race(page, server, "tabs01", 2))
    page.close()

    tab = open_page(browser, link, fake_gamepad=False)  # a new tab from the join link
    keyboard_check(tab)
    health.append(race(tab, server, "tabs01", 3))
    tab.close()

    other = browser.new_context()  # another browser: nothing kept from the first
    try:
        fresh = open_page(ContextPages(other), link, fake_gamepad=False)
        keyboard_check(fresh)
        health.append(race(fresh, server, "tabs01", 4))

        config = server.config
        server.__exit__(None, None, None)  # the server restarts; the page reconnects by itself
        with LiveServer(config) as again:
            wait_phase(fresh, "ready", trial=5, timeout=60)
            health.append(race(fresh, again, "tabs01", 5))
            connections = [
                t["input_connection"] for t in again.state.store.ticks(trials_of(again, "tabs01")[-1]["id"])
            ]
        # while the server was down, the page's reconnection attempts were refused; nothing else
        assert [e for e in fresh.errors if "ERR_CONNECTION_REFUSED" not in e] == []
    finally:
        other.close()
    assert [h["stale_ticks"] for h in health] == [0] * 5, health
    assert all(h["valid"] and h["ticks"] == 10 for h in health)
    assert set(connections) == {1}  # the restarted server's first connection


def test_a_second_tab_takes_over_and_the_first_stops(browser, live_server_factory):
    server = live_server_factory(**SHORT)
    made = create_participant(server, "tabs02", practice=0, trials_per_controller=1)
    link = server.http + made["join_url"]
    first = open_page(browser, link, fake_gamepad=False)
    keyboard_to_race(first)
    wait_phase(first, "ready", trial=1)
    second = open_page(browser, link, fake_gamepad=False)
    keyboard_check(second)
    first.wait_for_selector("#screen-error:not([hidden])")
    assert "another tab or window" in first.inner_text("#error-text")
    assert first.inner_text("#error-title") == "This tab has stopped"
    sent = first.evaluate("() => window.__racelab.sent")
    health = race(second, server, "tabs02", 1)
    assert first.evaluate("() => window.__racelab.sent") == sent  # the first tab sent nothing more
    assert health["stale_ticks"] == 0 and health["connections"] == [2]
    inputs = server.state.store.inputs(trials_of(server, "tabs02")[-1]["id"])
    assert inputs and {r["connection"] for r in inputs} == {2}  # every stored input is the second tab's


def test_a_keyboard_choice_never_silently_replaces_a_saved_wheel_calibration(browser, live_server_factory):
    server = live_server_factory(**SHORT)
    made = create_participant(server, "tabs03", practice=0, trials_per_controller=1)
    page = open_page(browser, server.http + made["join_url"], fake_gamepad=False)
    # the wheel's calibration is saved (in another tab, say) before this page chooses a device
    agree(page)
    headers = {"Authorization": f"Bearer {made['token']}"}
    saved = httpx.put(f"{server.http}/api/me/calibration", json=GAMEPAD, headers=headers).json()
    page.reload()
    page.wait_for_selector("#screen-check:not([hidden])")
    for key in ("ArrowLeft", "ArrowRight", "ArrowUp", "ArrowDown"):
        page.keyboard.press(key)
    page.click("#check-keyboard-continue")  # the first press asks
    wait_for(lambda: "is saved" in page.inner_text("#banner"), what="the question")
    assert participant_row(server, "tabs03")["calibration"]["saved_at"] == saved["saved_at"]
    page.click("#check-keyboard-continue")  # the second replaces it, on purpose
    page.wait_for_selector("#screen-race:not([hidden])")
    assert participant_row(server, "tabs03")["calibration"]["device"] == "keyboard"
    assert page.errors == []


def test_a_declined_participant_reset_by_the_experimenter_sees_the_consent_form_again(browser, live_server):
    made = create_participant(live_server, "tabs04", practice=0, trials_per_controller=1)
    page = open_page(browser, live_server.http + made["join_url"], fake_gamepad=False)
    decline(page)
    with live_server.client() as http:
        assert http.post("/api/participants/tabs04/consent/reset").status_code == 200
    page.reload()  # the same tab, signed in by its credential
    page.wait_for_selector("#screen-consent:not([hidden])")
    agree(page)
    page.wait_for_selector("#screen-check:not([hidden])")
    consent = participant_row(live_server, "tabs04")["consent"]
    assert consent["given"] is True and consent["history"][0]["given"] is False
    assert participant_row(live_server, "tabs04")["status"] == "active"
    assert page.errors == []

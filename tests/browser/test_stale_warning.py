"""The participant page's HUD warns while the server reports the input stale (static/README.md)."""

from __future__ import annotations

import re

from tests.support.join_page import agree, create_participant, page_state, ticks_of, trials_of, wait_for


def test_the_hud_warns_while_the_inputs_do_not_reach_the_server(browser, live_server_factory):
    # 50 ms of real time per tick: a 10 s race lasts about 2.5 s; the simulated clock waits for the
    # page's input (app/live/README.md), so only the dropped messages make it stale
    server = live_server_factory(tick_pause_ms=50.0, settings_overrides=["trial.duration_s=10"])
    made = create_participant(server, "stale01", practice=0, trials_per_controller=1)
    page = browser.new_page()
    dropping = {"on": False, "dropped": 0}

    def route(page_socket):  # every message passes, but the page's inputs while "dropping"
        server_socket = page_socket.connect_to_server()

        def from_page(message):
            if dropping["on"] and '"input"' in str(message):
                dropping["dropped"] += 1
                return
            server_socket.send(message)

        page_socket.on_message(from_page)

    page.route_web_socket(re.compile(r"/ws\?token="), route)
    page.goto(server.http + made["join_url"])

    def until(predicate, what: str, timeout: float = 30.0):
        return wait_for(predicate, page=page, timeout=timeout, what=what)  # routes run while it waits

    def phase() -> str | None:
        state = page_state(page)
        return state and state["phase"]

    agree(page)
    for key in ("ArrowLeft", "ArrowRight", "ArrowUp", "ArrowDown"):
        page.keyboard.press(key)
    page.click("#check-keyboard-continue")  # waits until the check has seen every key
    until(lambda: phase() == "ready", "the ready screen")
    page.keyboard.down("ArrowUp")
    page.keyboard.press("Enter")
    until(lambda: phase() == "running" and page_state(page)["t"] >= 1.0, "a running race")
    assert page.is_hidden("#hud-stale") and not page_state(page)["input_stale"]

    dropping["on"] = True
    until(lambda: page_state(page)["input_stale"] and page.is_visible("#hud-stale"), "the stale warning")
    dropping["on"] = False
    until(lambda: not page_state(page)["input_stale"] and page.is_hidden("#hud-stale"), "the warning gone")
    page.keyboard.up("ArrowUp")
    assert dropping["dropped"] > 0
    until(lambda: phase() in ("ready", "done") and trials_of(server, "stale01"), "the end of the trial", 60)
    server.state.store.flush()
    trial = trials_of(server, "stale01")[0]
    stale = [t["step"] for t in ticks_of(server, trial["id"]) if t["input_stale"]]
    assert stale, "the server stored the stale ticks"
    page.close()

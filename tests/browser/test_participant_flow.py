"""The participant page in a real chromium against a real server and SQLite file.

Expected inputs are worked out by hand here from the raw readings the fake devices give and the
calibration the test performs (app/server/calibration.py states the formulas), not by the page's
code. The simulated clock runs each 0.2 s tick after ``tick_pause_ms`` of real time.
"""

from __future__ import annotations

import math

import pytest
import websockets

from tests.support.join_page import (
    G29_CHROME_ID,
    agree,
    consent_answer,
    create_participant,
    database,
    decline,
    drop_connections,
    next_frames,
    open_page,
    participant_row,
    press_pad_button,
    session_of,
    set_pad,
    ticks_of,
    trials_of,
    wait_for,
    wait_phase,
    wait_race_time,
)
from tests.support.sockets import connect

FAST = {"tick_pause_ms": 50.0, "settings_overrides": ["trial.duration_s=8"]}
"""Server settings of these tests: 8 s trials (40 ticks), 50 ms of real time per tick (so the
page's input, 0.5 s of race time old, goes stale after 125 ms of real time)."""
VISER_WINDOW = (1000, 640)
"""Browser window of the tests that show the Viser view (software-rendered: keep it small)."""

OUTCOME_TEXTS = {
    "overtaken": "You overtook the robot!",
    "blocked": "Blocked: the robot held you off.",
    "collision": "Collision: the robots touched.",
}
"""The outcome texts as static/README.md promises them."""


def classify(ticks, expected: dict[str, tuple[float, float, float]]) -> tuple[list[str], int]:
    """Name of the expected input each fresh tick carries (AssertionError if none), and the stale count."""
    names, stale = [], 0
    for tick in ticks:
        if tick["input_stale"]:
            stale += 1
            assert (tick["steering"], tick["throttle"], tick["brake"]) == (0.0, 0.0, 0.0)
            continue
        got = (tick["steering"], tick["throttle"], tick["brake"])
        match = [name for name, values in expected.items() if all(map(_close, got, values))]
        assert match, f"tick {tick['step']} carries {got}, none of {expected}"
        names.append(match[0])
    return names, stale


def _close(a: float, b: float) -> bool:
    return math.isclose(a, b, rel_tol=0, abs_tol=1e-9)


def assert_switches_once(names: list[str], first: str, second: str) -> None:
    """The fresh ticks carry ``first`` for a while, then ``second`` to the end."""
    assert names[0] == first and names[-1] == second, names
    switch = names.index(second)
    assert set(names[:switch]) == {first} and set(names[switch:]) == {second}, names
    assert switch >= 5 and len(names) - switch >= 5, names


def test_a_participant_with_a_wheel_joins_calibrates_and_races_to_the_end(browser, live_server_factory):
    server = live_server_factory(**FAST)
    made = create_participant(server, "wheel01", practice=1, trials_per_controller=1)
    page = open_page(browser, server.http + made["join_url"])
    agree(page)

    # input check: no wheel until its first input, so the keyboard is offered
    assert page.is_visible("#check-keyboard") and page.is_hidden("#check-pad-continue")
    page.evaluate(
        "([id]) => window.__fakePad.plug(id, '', [0.1, 1, 1, 1, 0, 0], 16)", [G29_CHROME_ID]
    )  # wheel a little off centre, pedals resting at +1 (Chrome on Linux: throttle axis 2, brake 3)
    next_frames(page)
    assert page.is_hidden("#check-keyboard")
    assert page.is_disabled("#check-pad-continue")
    assert "g29_chrome_linux" in page.text_content("#check-pads")  # in the experimenter details
    for axes in ({0: -0.9}, {0: 0.7}, {0: 0.1}, {2: -0.8}, {2: 1.0}):
        set_pad(page, axes=axes)
    assert page.is_disabled("#check-pad-continue")  # the brake has not been pressed yet
    set_pad(page, axes={3: -0.6})
    set_pad(page, axes={3: 1.0})
    page.click("#check-pad-continue")

    # calibration: rest, full left, full right, throttle, brake
    page.wait_for_selector("#screen-calibrate:not([hidden])")
    for axes in ({}, {0: -0.9}, {0: 0.7}, {0: 0.1, 2: -0.8}, {2: 1.0, 3: -0.6}):
        set_pad(page, axes=axes)
        page.click("#calibrate-record")
    assert "axis 3" in page.text_content("#calibrate-found")
    set_pad(page, axes={3: 1.0})
    page.check("#details-toggle")  # the dead zones are experimenter details
    page.fill("#calibrate-dead-zone", "0.05")
    page.fill("#calibrate-pedal-dead-zone", "0.02")
    page.click("#calibrate-save")
    page.wait_for_selector("#screen-race:not([hidden])")

    stored = participant_row(server, "wheel01")
    assert stored["status"] == "active" and stored["consent"]["given"] is True
    calibration = stored["calibration"]
    assert calibration["device"] == "gamepad" and calibration["gamepad_id"] == G29_CHROME_ID
    assert calibration["profile"] == "g29_chrome_linux"
    assert calibration["steering"] == {
        "control": {"kind": "axis", "index": 0},
        "centre": 0.1,
        "left": -0.9,
        "right": 0.7,
    }
    assert calibration["throttle"] == {"control": {"kind": "axis", "index": 2}, "rest": 1.0, "pressed": -0.8}
    assert calibration["brake"] == {"control": {"kind": "axis", "index": 3}, "rest": 1.0, "pressed": -0.6}
    assert (calibration["invert_steering"], calibration["dead_zone"], calibration["pedal_dead_zone"]) == (
        False,
        0.05,
        0.02,
    )

    # by hand: steering (raw - centre) / (end - centre), then dead zone 0.05 rescaled;
    # pedals (raw - rest) / (pressed - rest), then dead zone 0.02 rescaled
    a_raw = {0: -0.4, 2: 0.2, 3: 1.0}  # half left; throttle 0.8 / 1.8 of its travel; brake released
    a = ((0.5 - 0.05) / 0.95, (0.8 / 1.8 - 0.02) / 0.98, 0.0)
    b_raw = {0: 0.5, 2: -0.8, 3: 0.4}  # 0.4 / 0.6 of the right lock; full throttle; brake 0.6 / 1.6
    b = (-(0.4 / 0.6 - 0.05) / 0.95, 1.0, (0.6 / 1.6 - 0.02) / 0.98)

    # trial 1 (practice): start with a wheel button, switch inputs at 3 s, see the outcome
    state = wait_phase(page, "ready", trial=1)
    assert state["practice"] is True and "practice" in page.inner_text("#overlay-title")
    set_pad(page, axes=a_raw)
    press_pad_button(page, 0)
    wait_phase(page, "running", trial=1)
    wait_race_time(server, "wheel01", 3.0)
    set_pad(page, axes=b_raw)
    wait_phase(page, "ready", trial=2)
    trial = trials_of(server, "wheel01")[0]
    assert trial["status"] == "finished" and trial["practice"] == 1 and trial["plan_index"] == 0
    outcome = page.get_attribute("#hud-outcome", "data-outcome")
    assert outcome == trial["outcome"] and page.is_visible("#hud-outcome")
    assert page.inner_text("#hud-outcome") == f"Trial 1: {OUTCOME_TEXTS[outcome]}"
    ticks = ticks_of(server, trial["id"])
    assert len(ticks) == round(trial["time_s"] / 0.2)
    names, stale = classify(ticks, {"a": a, "b": b})
    assert stale <= len(ticks) // 5, f"{stale} of {len(ticks)} ticks had no fresh input"
    assert_switches_once(names, "a", "b")

    # trials 2 and 3 (measured), then the thanks page
    for n in (2, 3):
        wait_phase(page, "ready", trial=n)
        set_pad(page, axes=a_raw)
        press_pad_button(page, 1)
        wait_phase(page, "running", trial=n)
    page.wait_for_selector("#screen-thanks:not([hidden])", timeout=30_000)
    trials = trials_of(server, "wheel01")
    assert [(t["plan_index"], t["status"], t["practice"]) for t in trials] == [
        (0, "finished", 1),
        (1, "finished", 0),
        (2, "finished", 0),
    ]
    assert {t["controller"] for t in trials[1:]} == {"conventional", "mixed"}
    names, _ = classify(ticks_of(server, trials[2]["id"]), {"a": a})
    assert len(names) >= 20
    stored = participant_row(server, "wheel01")
    assert (stored["status"], stored["plan_position"]) == ("done", 3)
    assert page.errors == []


def test_a_participant_with_the_keyboard_drives_trials_with_their_keys(browser, live_server_factory):

    # 100 ms of real time per tick: fewer scene updates per second for the software renderer
    server = live_server_factory(viser=True, tick_pause_ms=100.0, settings_overrides=["trial.duration_s=8"])
    made = create_participant(server, "keys01", practice=0, trials_per_controller=1)
    page = open_page(browser, server.http + made["join_url"], fake_gamepad=False, size=VISER_WINDOW)
    agree(page)
    assert page.is_visible("#check-keyboard") and page.is_disabled("#check-keyboard-continue")
    for key in ("ArrowLeft", "KeyD", "ArrowUp"):
        page.keyboard.press(key)
    next_frames(page)
    assert page.is_disabled("#check-keyboard-continue")  # the brake key is still untried
    page.keyboard.press("KeyS")
    next_frames(page)
    page.click("#check-keyboard-continue")
    page.wait_for_selector("#screen-race:not([hidden])")
    calibration = participant_row(server, "keys01")["calibration"]
    assert calibration["device"] == "keyboard" and calibration["steering"] is None

    # trial 1: throttle only (A); pause at 2 s and look into the Viser client's scene
    wait_phase(page, "ready", trial=1)
    page.keyboard.down("ArrowUp")
    page.keyboard.press("Enter")
    wait_race_time(server, "keys01", 2.0)
    with server.client() as http:  # a pause holds the race; the keys held go on after the resume
        assert http.post("/api/sessions/keys01/pause").json()["paused"] is True
        assert http.post("/api/sessions/keys01/resume").json()["paused"] is False
    wait_race_time(server, "keys01", 4.4)
    page.keyboard.down("KeyA")  # B: full left with the throttle (one key more, so no in-between state)
    wait_phase(page, "ready", trial=2)
    for key in ("ArrowUp", "KeyA"):
        page.keyboard.up(key)
    trial = trials_of(server, "keys01")[0]
    assert trial["status"] == "finished" and trial["input_source"] == "browser"
    assert page.get_attribute("#hud-outcome", "data-outcome") == trial["outcome"]
    assert page.inner_text("#hud-outcome") == f"Trial 1: {OUTCOME_TEXTS[trial['outcome']]}"
    ticks = ticks_of(server, trial["id"])
    # the keyboard's steering ramps to full lock in 0.6 s of the page's time (static/js/keyboard.js):
    # the ticks in between carry it rising, with the throttle held
    ramp = [t for t in ticks if not t["input_stale"] and 0 < t["steering"] < 1]
    assert ramp and [t["steering"] for t in ramp] == sorted(t["steering"] for t in ramp)
    assert all((t["throttle"], t["brake"]) == (1.0, 0.0) for t in ramp)
    assert [t["step"] for t in ramp] == list(range(ramp[0]["step"], ramp[-1]["step"] + 1))
    ramped = {t["step"] for t in ramp}
    steady = [t for t in ticks if t["step"] not in ramped]
    names, stale = classify(steady, {"a": (0.0, 1.0, 0.0), "b": (1.0, 1.0, 0.0)})
    assert stale <= 15
    assert_switches_once(names, "a", "b")

    # trial 2 with no key held: every fresh tick is wheel centred, pedals released
    page.keyboard.press("Enter")
    page.wait_for_selector("#screen-thanks:not([hidden])", timeout=60_000)
    second = trials_of(server, "keys01")[1]
    names, _ = classify(ticks_of(server, second["id"]), {"idle": (0.0, 0.0, 0.0)})
    assert len(names) >= 30
    assert participant_row(server, "keys01")["status"] == "done"
    assert page.errors == []


CAMERA = """() => {
  // the camera in the scene's own frame (z up), not in three.js' world (y up)
  const root = window.__viserMutable.nodeRefFromName[""];
  const p = root.worldToLocal(window.__viserMutable.camera.position.clone());
  return [p.x, p.y, p.z];
}"""
VISIBLE = "(name) => { const node = window.__viserSceneTree.getState()[name]; return Boolean(node && node.effectiveVisibility); }"
LAYERS = """() => {
  const tree = window.__viserSceneTree.getState();
  const out = {};
  for (let k = 0; k < 3; k++) {
    for (const name of [`/race/predicted/level${k}`, `/race/belief/level${k}`]) {
      const props = tree[name].message.props;
      out[name] = {
        points: props.points ? Array.from(props.points) : null,
        dimensions: props.dimensions ? Array.from(props.dimensions) : null,
      };
    }
  }
  return out;
}"""
SCENE = """() => {
  const tree = window.__viserSceneTree.getState();
  const refs = window.__viserMutable.nodeRefFromName;
  const out = {};
  for (const name of ["/race/ego", "/race/opponent", "/race/best", "/race/fail_safe", "/race/mixed"]) {
    const node = tree[name];
    if (!node) return null;
    const props = node.message.props;
    const ref = refs[name];
    out[name] = {
      visible: Boolean(node.effectiveVisibility),
      color: props.color ? Array.from(props.color) : null,
      dimensions: props.dimensions ? Array.from(props.dimensions) : null,
      points: props.points ? Array.from(props.points) : null,
      colors: props.colors ? Array.from(props.colors) : null,
      position: ref ? [ref.position.x, ref.position.y, ref.position.z] : null,
    };
  }
  return { scene: out };
}"""


def _viser_frame(page, server):
    """The page's Viser iframe once it shows the Viser client (asked of the browser, not cached)."""
    frame = page.query_selector("#viser").content_frame()
    return frame if frame and frame.url.startswith(f"http://127.0.0.1:{server.state.viz.port}/") else None


def _triples(flat: list[float]) -> list[list[float]]:
    return [flat[i : i + 3] for i in range(0, len(flat), 3)]


def page_state_when_drawn(page, frame) -> dict:
    """The paused race as the page last got it and as the Viser scene draws it, once they agree."""

    def drawn():
        state = page.evaluate("() => window.__racelab.state")
        view = frame.evaluate(SCENE)
        if not view or not state or len(state["best"]) != 25:
            return None
        ego, opponent = view["scene"]["/race/ego"]["position"], view["scene"]["/race/opponent"]["position"]
        if ego is None or opponent is None or not view["scene"]["/race/best"]["visible"]:
            return None
        same = all(
            abs(p[0] - s["x"]) < 1e-4 and abs(p[1] - s["y"]) < 1e-4
            for p, s in ((ego, state["ego"]), (opponent, state["opponent"]))
        )
        return {**view, "state": state} if same else None

    return wait_for(drawn, timeout=30, interval=0.1, what="the Viser scene to show the page's state")


def test_declining_stores_only_the_decline(browser, live_server):
    made = create_participant(live_server, "nope01", practice=1, trials_per_controller=1)
    page = open_page(browser, live_server.http + made["join_url"])
    decline(page)
    stored = participant_row(live_server, "nope01")
    assert stored["status"] == "declined"
    assert stored["consent"]["given"] is False and stored["consent"]["form"] == "consent_template.md"
    assert stored["calibration"] is None and stored["plan_position"] == 0
    assert database(live_server).execute("select count(*) from trials").fetchone()[0] == 0
    assert "nope01" not in live_server.state.sessions.sessions
    page.reload()
    page.wait_for_selector("#screen-declined:not([hidden])")
    with live_server.client() as http:
        token = {"Authorization": f"Bearer {made['token']}"}
        refused = http.put("/api/me/calibration", json={"device": "keyboard"}, headers=token)
        assert refused.status_code == 409 and "consent" in refused.json()["detail"]
        answer = consent_answer(http, headers=token)
        changed = http.post("/api/me/consent", json=answer, headers=token)
        assert changed.status_code == 409 and "declined" in changed.json()["detail"]
    assert participant_row(live_server, "nope01")["calibration"] is None

    url = f"{live_server.ws}?token={made['token']}"
    with pytest.raises(websockets.InvalidStatus) as refused, connect(url, open_timeout=10) as ws:
        ws.recv(timeout=10)  # no race for someone who declined
    assert refused.value.response.status_code == 403
    assert "nope01" not in live_server.state.sessions.sessions
    assert page.errors == []


def test_a_lost_connection_shows_a_banner_reconnects_and_repeats_the_trial(browser, live_server_factory):
    server = live_server_factory(**FAST)
    made = create_participant(server, "drop01", practice=0, trials_per_controller=1)
    page = open_page(browser, server.http + made["join_url"], fake_gamepad=False)
    agree(page)
    for key in ("KeyA", "KeyD", "KeyW", "KeyS"):
        page.keyboard.press(key)
    page.click("#check-keyboard-continue")
    wait_phase(page, "ready", trial=1)
    assert page.is_visible("#minimap-large") and page.is_hidden("#viser")  # no Viser on this server
    page.keyboard.down("KeyW")
    page.keyboard.press("Enter")
    wait_race_time(server, "drop01", 1.0)
    assert drop_connections(server, "drop01") == 1
    wait_for(lambda: "lost" in page.inner_text("#banner"), what="the lost-connection banner")
    state = wait_phase(page, "ready", trial=1)  # after the reconnection
    assert len(session_of(server, "drop01").sockets) == 1
    assert "repeated" in page.inner_text("#overlay-text")
    wait_for(
        lambda: page.is_hidden("#banner") or "Reconnected" in page.inner_text("#banner"), what="the banner"
    )
    aborted = trials_of(server, "drop01")[0]
    assert aborted["status"] == "aborted" and aborted["abort_reason"] == "participant disconnected"
    assert state["trials"] == 2
    page.keyboard.press("Enter")
    wait_phase(page, "ready", trial=2, timeout=60)
    trials = trials_of(server, "drop01")
    assert [(t["plan_index"], t["status"]) for t in trials] == [(0, "aborted"), (0, "finished")]
    names, _ = classify(ticks_of(server, trials[1]["id"]), {"w": (0.0, 1.0, 0.0)})
    assert len(names) >= 30
    session = session_of(server, "drop01")
    assert session.position == 1
    page.keyboard.up("KeyW")
    assert page.errors == []

"""Keyboard driving in chromium: the ramps of what the page sends, checked against the ramp worked
out here from the sent messages' own clock, and the wall: a participant who steers into it is told,
every stored tick says so, the trial counts it, and the chase camera keeps both robots in view.

Ramp times are the defaults of ``keyboard.*``: full lock in 0.6 s, back to centre in 0.3 s, full
brake in 0.3 s, released in 0.2 s. The page ramps at each 60 Hz sample over the time since the
last one, so a key's ramp starts at the last sample before the key was seen.
"""

from __future__ import annotations

import csv
import json
import math

import pytest

from app.race.export import export_to_folder
from tests.browser.test_input_stream import LOG_SENT
from tests.browser.test_race_view import IN_FRAME, SMALL, keyboard_to_race, viser_frame
from tests.support.browser import artifact
from tests.support.join_page import (
    create_participant,
    database,
    open_page,
    ticks_of,
    trials_of,
    wait_for,
    wait_phase,
    wait_race_time,
)

KEY_TIMES = """() => {
  // when each key went down and up, on the page's clock (event.timeStamp is performance.now())
  window.__keyTimes = [];
  for (const kind of ["keydown", "keyup"]) {
    window.addEventListener(kind, (e) => !e.repeat && window.__keyTimes.push([kind, e.code, e.timeStamp]));
  }
  return true;
}"""


def _ramp_check(sent: list[dict], key: str, field: str, rise_s: float, fall_s: float) -> dict:
    """Check ``field`` of the sent messages across one press of ``key`` against the closed-form
    ramp: from the last sample before the press, value = (t - t0) / rise, capped at 1; from the last
    sample with the key held (value p), value = p - (t - t1) / fall, down to 0. Returns the figures."""
    held = [key in m["raw"].get("keys", []) for m in sent]
    first = held.index(True)
    last = len(held) - 1 - held[::-1].index(True)
    assert first > 0 and all(held[first : last + 1]) and not any(held[last + 1 :])
    t0 = sent[first - 1]["t_client"]
    assert sent[first - 1][field] == 0.0
    for m in sent[first : last + 1]:
        expected = min(1.0, (m["t_client"] - t0) / 1000 / rise_s)
        assert m[field] == pytest.approx(expected, abs=1e-9), (m["seq"], m[field], expected)
    t1, peak = sent[last]["t_client"], sent[last][field]
    back = sent[last + 1 :]
    assert back and back[-1][field] == 0.0, "the value went back to 0 after the release"
    for m in back:
        expected = max(0.0, peak - (m["t_client"] - t1) / 1000 / fall_s)
        assert m[field] == pytest.approx(expected, abs=1e-9), (m["seq"], m[field], expected)
    return {
        "t0": t0,  # the last sample before the key was seen
        "seen": sent[first]["t_client"],  # the first sample that saw it held
        "t1": t1,  # the last sample that saw it held
        "gone": back[0]["t_client"],  # the first that saw it released
        "peak": peak,
    }


def _press(times: list, code: str) -> tuple[float, float]:
    down = next(t for kind, c, t in times if kind == "keydown" and c == code)
    up = next(t for kind, c, t in times if kind == "keyup" and c == code and t > down)
    return down, up


def test_held_keys_ramp_the_sent_steering_and_brake_at_the_set_rates(browser, live_server_factory):
    server = live_server_factory(clock="real", countdown_s=0.4, settings_overrides=["trial.duration_s=5"])
    made = create_participant(server, "ramp01", practice=0, trials_per_controller=1)
    page = open_page(browser, server.http + made["join_url"], fake_gamepad=False)
    keyboard_to_race(page)
    wait_phase(page, "ready", trial=1)
    assert page.evaluate("() => window.__racelab.setup.keyboard") == {
        "steer_s": 0.6,
        "centre_s": 0.3,
        "pedal_s": 0.3,
        "pedal_release_s": 0.2,
    }
    assert page.evaluate(LOG_SENT) and page.evaluate(KEY_TIMES)
    page.keyboard.press("Enter")
    wait_phase(page, "running", trial=1)
    page.keyboard.down("ArrowLeft")  # held 0.3 s: half a lock
    page.wait_for_timeout(300)
    page.keyboard.up("ArrowLeft")
    page.wait_for_timeout(400)
    page.keyboard.down("KeyS")  # the brake, held 0.15 s: half of it
    page.wait_for_timeout(150)
    page.keyboard.up("KeyS")
    page.wait_for_timeout(400)
    page.keyboard.down("ArrowRight")  # held 1 s: full lock after 0.6 s
    page.wait_for_timeout(1000)
    page.keyboard.up("ArrowRight")
    page.wait_for_timeout(500)
    sent = page.evaluate("() => window.__sent")
    times = page.evaluate("() => window.__keyTimes")
    wait_phase(page, "finished", trial=1, timeout=30)

    first_left = [m for m in sent if m["t_client"] < _press(times, "ArrowRight")[0] - 100]
    left = _ramp_check(first_left, "left", "steering", 0.6, 0.3)
    # the measured press came before the first sample that saw it, its release before the first
    # sample that saw the key up (the events' own timestamps)
    down, up = _press(times, "ArrowLeft")
    assert down <= left["seen"] and left["seen"] < up <= left["gone"]
    brake = _ramp_check(sent, "brake", "brake", 0.3, 0.2)
    down, up = _press(times, "KeyS")
    assert down <= brake["seen"] and brake["seen"] < up <= brake["gone"]
    assert left["peak"] > 0 and brake["peak"] > 0

    right = [dict(m, steering=-m["steering"]) for m in sent if m["t_client"] > left["t1"] + 400]
    full = _ramp_check(right, "right", "steering", 0.6, 0.3)
    assert full["peak"] == 1.0
    # how long the full lock took, on the page's clock: 0.6 s after the ramp began
    reached = next(m["t_client"] for m in right if m["steering"] == 1.0)
    previous = max(m["t_client"] for m in right if m["t_client"] < reached)
    assert previous - full["t0"] < 600 <= reached - full["t0"]

    # the server stored what the page sent, ramp and all
    trial = trials_of(server, "ramp01")[0]
    stored = {
        r["seq"]: (r["steering"], r["brake"])
        for r in database(server).execute("select * from inputs where trial_id = ?", (trial["id"],))
    }
    assert all(stored[m["seq"]] == (m["steering"], m["brake"]) for m in sent if m["seq"] in stored)
    assert sum(m["seq"] in stored for m in sent) >= len(sent) - 5
    assert page.errors == []


def test_the_experimenters_ramp_times_reach_the_page(browser, live_server_factory):
    # a slow ramp, as an experimenter could set it: full lock in 4 s, back to centre in 1 s
    server = live_server_factory(
        clock="real",
        countdown_s=0.4,
        settings_overrides=["trial.duration_s=6", "keyboard.steer_s=4", "keyboard.centre_s=1"],
    )
    made = create_participant(server, "ramp02", practice=0, trials_per_controller=1)
    page = open_page(browser, server.http + made["join_url"], fake_gamepad=False)
    keyboard_to_race(page)
    wait_phase(page, "ready", trial=1)
    assert page.evaluate(LOG_SENT)
    page.keyboard.press("Enter")
    wait_phase(page, "running", trial=1)
    page.keyboard.down("ArrowRight")
    wait_for(
        lambda: page.evaluate("() => window.__racelab.lastInput.steering") < -0.2, what="part way", page=page
    )
    page.locator(".hud").screenshot(path=str(artifact("keyboard_ramp_part_way.png")))
    page.keyboard.up("ArrowRight")
    wait_for(
        lambda: page.evaluate("() => window.__racelab.lastInput.steering") == 0, what="centred", page=page
    )
    page.wait_for_timeout(100)
    sent = [dict(m, steering=-m["steering"]) for m in page.evaluate("() => window.__sent")]
    ramp = _ramp_check(sent, "right", "steering", 4.0, 1.0)
    assert 0.2 < ramp["peak"] < 1
    trial = trials_of(server, "ramp02")[0]
    assert trial["settings"] and json.loads(trial["settings"])["keyboard"]["steer_s"] == 4.0
    assert page.errors == []


PROJECTED = """() => {
  // both robots' boxes through the Viser client's own three.js camera: normalised device
  // coordinates of each box's 8 corners (inside the view: every one in [-1, 1])
  const m = window.__viserMutable, camera = m.camera;
  const out = { fov: camera.fov, aspect: camera.aspect };
  for (const name of ["/race/ego", "/race/opponent"]) {
    const ref = m.nodeRefFromName[name];
    const body = m.nodeRefFromName[`${name}/body`];
    const corners = [];
    for (const [x, y, z] of [[1,1,1],[1,1,-1],[1,-1,1],[1,-1,-1],[-1,1,1],[-1,1,-1],[-1,-1,1],[-1,-1,-1]]) {
      const p = body.position.clone();
      p.set(0.15 * x, 0.15 * y, 0.05 + 0.05 * z);
      ref.localToWorld(p);
      p.project(camera);
      corners.push([p.x, p.y, p.z]);
    }
    out[name] = corners;
  }
  return out;
}"""


def _both_in_view(frame) -> dict | None:
    seen = frame.evaluate(PROJECTED)
    inside = all(
        abs(c[0]) <= 1 and abs(c[1]) <= 1 and c[2] < 1
        for n in ("/race/ego", "/race/opponent")
        for c in seen[n]
    )
    return seen if inside else None


def _own_contact(y: float, theta: float) -> int:
    reach = 0.15 * (abs(math.cos(theta)) + abs(math.sin(theta)))
    return 1 if y + reach >= 2.5 - 1e-9 else -1 if y - reach <= 0.5 + 1e-9 else 0


def test_steering_into_the_wall_is_shown_stored_and_counted_and_the_camera_keeps_both(
    browser, live_server_factory, tmp_path
):
    server = live_server_factory(
        viser=True, clock="real", countdown_s=0.4, result_s=1.0, settings_overrides=["trial.duration_s=24"]
    )
    made = create_participant(server, "wall01", practice=0, trials_per_controller=1)
    page = open_page(browser, server.http + made["join_url"], fake_gamepad=False, size=SMALL)
    keyboard_to_race(page)
    wait_phase(page, "ready", trial=1)
    frame = viser_frame(page)
    page.keyboard.down("ArrowUp")
    page.keyboard.press("Enter")
    wait_phase(page, "running", trial=1)
    wait_race_time(server, "wall01", 0.6)
    page.keyboard.down("ArrowLeft")  # about 1.5 s of full lock (with the ramp): facing the left wall
    wait_race_time(server, "wall01", 2.4)
    page.keyboard.up("ArrowLeft")  # and on, into the wall
    page.wait_for_selector("#hud-wall:not([hidden])", timeout=20_000)
    assert page.inner_text("#hud-wall") == "Touching the left wall"
    assert page.inner_text("#view-wall") == "Touching the left wall"
    # pinned, facing the wall: the camera shows both robots
    seen = wait_for(lambda: _both_in_view(frame), what="both robots in the 3D view", page=page)
    assert seen["fov"] == pytest.approx(60.0)
    page.screenshot(path=str(artifact("wall_contact_pinned.png")))
    page.keyboard.down("ArrowRight")  # away from the wall: the message goes
    page.wait_for_selector("#hud-wall[hidden]", state="attached", timeout=20_000)
    assert page.evaluate("() => window.__racelab.state.phase") == "running"
    assert page.is_hidden("#view-wall")
    page.keyboard.up("ArrowRight")
    # the 3D view (slow when it renders in software) shows the robot off the wall, both in view
    wait_for(
        lambda: frame.evaluate(IN_FRAME, "/race/opponent")["y"] < 2.2 and _both_in_view(frame),
        what="the robot drawn off the wall",
        page=page,
        timeout=40,
    )
    page.screenshot(path=str(artifact("wall_contact_free.png")))
    # the 3D view's part is done: it stops drawing in software while the race goes on to its end
    page.evaluate("() => document.getElementById('viser').remove()")
    wait_phase(page, "ready", trial=2, timeout=60)
    page.keyboard.up("ArrowUp")

    trial = trials_of(server, "wall01")[0]
    assert trial["status"] == "finished"
    ticks = ticks_of(server, trial["id"])
    contact = [t["wall_contact"] for t in ticks]
    assert contact == [_own_contact(t["opponent_y"], t["opponent_theta"]) for t in ticks]
    assert 1 in contact and contact[0] == 0
    left_wall = [i for i, c in enumerate(contact) if c == 1]
    assert 0 in contact[left_wall[-1] :], "it got free of the left wall"
    assert trial["wall_contact_ticks"] == sum(c != 0 for c in contact)
    assert page.errors == []
    page.close()

    # the export carries the column, and the data dictionary explains it
    out = tmp_path / "export"
    out.mkdir()
    export_to_folder(server.config.db, out, fmt="csv", tables=["ticks", "trials"])
    with (out / "ticks.csv").open(newline="") as handle:
        exported = [row for row in csv.DictReader(handle) if row["trial_id"] == str(trial["id"])]
    assert [int(row["wall_contact"]) for row in exported] == contact
    with (out / "data_dictionary.csv").open(newline="") as handle:
        meanings = {(r["table"], r["column"]): r["meaning"] for r in csv.DictReader(handle)}
    assert "wall" in meanings[("ticks", "wall_contact")] and ("trials", "wall_contact_ticks") in meanings

    # the experimenter's trial page says how long the robot touched a wall
    board = browser.new_page(viewport={"width": 1280, "height": 720})
    board.goto(f"{server.http}/dashboard")
    board.fill("#token-input", server.token)
    board.click("#login-form button")
    board.wait_for_selector("#tab-participants:not([hidden])")
    board.click("#tabs [data-tab=trials]")
    board.click(f"#trials-table tr[data-trial='{trial['id']}']")
    board.wait_for_selector(f"#trial-detail[data-trial='{trial['id']}']")
    n = trial["wall_contact_ticks"]
    assert f"Wall contact: {n} ticks ({n * 0.2:.1f} s)." in board.text_content("#trial-source")
    board.locator("#trial-detail").screenshot(path=str(artifact("wall_contact_dashboard.png")))
    board.close()


def test_the_ramp_function_against_values_worked_out_by_hand(browser, live_server):
    page = browser.new_page()
    page.goto(f"{live_server.http}/health")
    got = page.evaluate(
        """async () => {
          const k = await import("/static/js/keyboard.js");
          const steer = [1 / 0.6, 1 / 0.3];
          const ramp = new k.KeyboardRamp({ steer_s: 0.6, centre_s: 0.3, pedal_s: 0, pedal_release_s: 0.2 });
          const held = new Set(["ArrowLeft", "ArrowUp"]);
          const first = ramp.update(held, 1000);  // no time has passed: only the instant pedal moves
          const later = ramp.update(held, 1300);
          const released = ramp.update(new Set(), 1400);
          return {
            half: k.rampTowards(0, 1, 0.3, ...steer),
            back: k.rampTowards(0.5, 0, 0.1, ...steer),
            reverse: k.rampTowards(1, -1, 0.45, ...steer),
            stopsAtTarget: k.rampTowards(0.2, -1, 5, ...steer),
            instant: k.rampTowards(0, 1, 0, Infinity, Infinity),
            first, later, released,
          };
        }"""
    )
    assert got["half"] == pytest.approx(0.5)  # 0.3 s of 0.6 s to full lock
    assert got["back"] == pytest.approx(0.5 - 0.1 / 0.3)  # towards centre at 1 / 0.3 per s
    # 1 -> 0 takes 0.3 s at the centring rate, the other 0.15 s go the other way at 1 / 0.6 per s
    assert got["reverse"] == pytest.approx(-0.25)
    assert got["stopsAtTarget"] == -1 and got["instant"] == 1
    assert got["first"] == {"steering": 0, "throttle": 1, "brake": 0}
    assert got["later"]["steering"] == pytest.approx(0.5) and got["later"]["throttle"] == 1
    # released: 0.1 s back at 1 / 0.3 per s, the throttle at 1 / 0.2 per s
    assert got["released"]["steering"] == pytest.approx(0.5 - 0.1 / 0.3)
    assert got["released"]["throttle"] == pytest.approx(0.5)
    page.close()

"""The participant page's JavaScript modules, run in chromium, against values worked out by hand."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest

from app.live.protocol import CLIENT_KEYS, CLIENT_OPTIONAL_KEYS, STATE_KEYS, parse_client_message
from app.server.calibration import Calibration
from tests.support.live import LiveServer, server_config

DEVICES = Path(__file__).resolve().parents[2] / "app" / "inputs" / "devices"


@pytest.fixture(scope="module")
def modules(browser, tmp_path_factory):
    """A page on a live server from which ``run(js)`` evaluates ``js`` with the modules imported."""
    with LiveServer(server_config(tmp_path_factory.mktemp("modules"))) as server:
        page = browser.new_page()
        page.goto(f"{server.http}/health")

        def run(body: str, arg=None):
            script = f"""async (arg) => {{
              const protocol = await import("/static/js/protocol.js");
              const mapping = await import("/static/js/mapping.js");
              const profiles = await import("/static/js/profiles.js");
              const calibration = await import("/static/js/calibration.js");
              {body}
            }}"""
            return page.evaluate(script, arg)

        yield run
        page.close()


def test_the_protocol_module_uses_the_servers_keys(modules):
    keys = modules("return { client: protocol.CLIENT_KEYS, state: protocol.STATE_KEYS };")
    assert keys == {"client": CLIENT_KEYS, "state": STATE_KEYS}
    built = modules(
        """return {
          input: protocol.inputMessage(7, 1234.5, { steering: 2, throttle: -0.5, brake: NaN },
            { axes: [0.5, -3, 0.123456], buttons: [1, 0.25] }),
          start: protocol.startMessage(),
          ping: protocol.pingMessage(),
          health: protocol.healthMessage({ fps: 14.5, inputHz: 2000, focused: 0, visible: true,
                                          device: "gamepad", deviceConnected: 1 }),
        };"""
    )
    for kind, message in built.items():
        required = set(CLIENT_KEYS[kind]) - set(CLIENT_OPTIONAL_KEYS[kind])
        assert required <= set(message) <= set(CLIENT_KEYS[kind])
        parse_client_message(json.dumps(message))  # the server takes what the page builds
    # out-of-range and non-finite values are clipped before they are sent
    assert (built["input"]["steering"], built["input"]["throttle"], built["input"]["brake"]) == (1, 0, 0)
    assert built["health"] == {
        "type": "health",
        "fps": 14.5,
        "input_hz": 1000,
        "focused": False,
        "visible": True,
        "device": "gamepad",
        "device_connected": True,
    }
    # raw device values travel beside the mapped ones, clipped and rounded to 1e-4
    assert built["input"]["raw"] == {"axes": [0.5, -1, 0.1235], "buttons": [1, 0.25]}
    state = {key: 0 for key in STATE_KEYS} | {"type": "state"}
    assert modules("return protocol.parseServerMessage(arg).type;", json.dumps(state)) == "state"
    del state["time_left"]
    error = modules(
        "try { protocol.parseServerMessage(arg); return null; } catch (e) { return e.message; }",
        json.dumps(state),
    )
    assert "time_left" in error


def test_steering_and_pedals_map_as_the_calibration_documents(modules):
    got = modules(
        """const range = { centre: 0.1, left: -0.9, right: 0.7 };
        const pedal = { rest: 1, pressed: -0.8 };
        return {
          halfLeft: mapping.steeringFrom(-0.4, range),
          halfLeftDz: mapping.steeringFrom(-0.4, range, { deadZone: 0.05 }),
          right: mapping.steeringFrom(0.5, range),
          beyondLeft: mapping.steeringFrom(-1, range),
          beyondRight: mapping.steeringFrom(1, range),
          centre: mapping.steeringFrom(0.1, range),
          inverted: mapping.steeringFrom(-0.4, range, { invert: true }),
          insideDz: mapping.steeringFrom(0.12, range, { deadZone: 0.05 }),
          nan: mapping.steeringFrom(NaN, range),
          rest: mapping.pedalFrom(1, pedal),
          floor: mapping.pedalFrom(-0.8, pedal),
          past: mapping.pedalFrom(-1, pedal),
          part: mapping.pedalFrom(0.2, pedal),
          partDz: mapping.pedalFrom(0.2, pedal, 0.02),
          tinyDz: mapping.pedalFrom(0.97, pedal, 0.02),
          button: mapping.pedalFrom(0.25, { rest: 0, pressed: 1 }),
        };"""
    )
    expected = {
        "halfLeft": 0.5,  # (-0.4 - 0.1) / (-0.9 - 0.1)
        "halfLeftDz": (0.5 - 0.05) / 0.95,
        "right": -0.4 / 0.6,  # towards the right end: (0.5 - 0.1) / (0.7 - 0.1), negative
        "beyondLeft": 1.0,
        "beyondRight": -1.0,
        "centre": 0.0,
        "inverted": -0.5,
        "insideDz": 0.0,  # |0.02 / 0.6| is inside 0.05
        "nan": 0.0,
        "rest": 0.0,
        "floor": 1.0,
        "past": 1.0,
        "part": 0.8 / 1.8,
        "partDz": (0.8 / 1.8 - 0.02) / 0.98,
        "tinyDz": 0.0,  # 0.03 / 1.8 = 1.7 % of travel, inside 2 %
        "button": 0.25,
    }
    assert got.keys() == expected.keys()
    for key, value in expected.items():
        assert math.isclose(got[key], value, abs_tol=1e-12), (key, got[key], value)


def test_a_pad_maps_through_its_calibration_and_an_untouched_pedal_counts_as_released(modules):
    got = modules(
        """const cal = {
          device: "gamepad",
          steering: { control: { kind: "axis", index: 0 }, centre: 0, left: -1, right: 1 },
          throttle: { control: { kind: "axis", index: 2 }, rest: 1, pressed: -1 },
          brake: { control: { kind: "button", index: 6 }, rest: 0, pressed: 1 },
          invert_steering: true, dead_zone: 0, pedal_dead_zone: 0,
        };
        const pad = { axes: [0.25, 0, 0, 0], buttons: [0, 0, 0, 0, 0, 0, 0.5] };
        return {
          moved: mapping.mapPad(pad, cal),
          untouched: mapping.mapPad(pad, cal, (c) => c.kind === "axis" && c.index === 2),
          keys: mapping.mapKeys(new Set(["KeyA", "ArrowUp", "ArrowDown"])),
          both: mapping.mapKeys(new Set(["ArrowLeft", "KeyD"])),
          none: mapping.mapKeys(new Set()),
        };"""
    )
    # axis 0 at +0.25 is a quarter towards "right" (+1), inverted: +0.25 left
    assert got["moved"] == {"steering": 0.25, "throttle": 0.5, "brake": 0.5}
    assert got["untouched"] == {"steering": 0.25, "throttle": 0, "brake": 0.5}  # 0 before any movement
    assert got["keys"] == {"steering": 1, "throttle": 1, "brake": 1}
    assert got["both"] == {"steering": 0, "throttle": 0, "brake": 0}
    assert got["none"] == {"steering": 0, "throttle": 0, "brake": 0}


CHROME_LINUX = (
    "Mozilla/5.0 (X11; Linux x86_64) AppleWebKit/537.36 (KHTML, like Gecko) Chrome/126.0 Safari/537.36"
)
FIREFOX_WINDOWS = "Mozilla/5.0 (Windows NT 10.0; Win64; x64; rv:128.0) Gecko/20100101 Firefox/128.0"
EDGE_WINDOWS = "Mozilla/5.0 (Windows NT 10.0; Win64; x64) AppleWebKit/537.36 (KHTML, like Gecko) Chrome/126.0 Safari/537.36 Edg/126.0"
SAFARI_MAC = "Mozilla/5.0 (Macintosh; Intel Mac OS X 14_5) AppleWebKit/605.1.15 (KHTML, like Gecko) Version/17.5 Safari/605.1.15"


@pytest.mark.parametrize(
    ("pad", "agent", "profile"),
    [
        (
            {"id": "Logitech G29 Driving Force Racing Wheel (Vendor: 046d Product: c24f)", "mapping": ""},
            CHROME_LINUX,
            "g29_chrome_linux",
        ),
        (
            {"id": "G29 Driving Force Racing Wheel (Vendor: 046d Product: c260)", "mapping": ""},
            EDGE_WINDOWS,
            "g29_chrome_windows",
        ),
        (
            {"id": "46d-c24f-Logitech G29 Driving Force Racing Wheel", "mapping": ""},
            FIREFOX_WINDOWS,
            "g29_firefox_windows",
        ),
        (
            {
                "id": "G920 Driving Force Racing Wheel for Xbox One (Vendor: 046d Product: c262)",
                "mapping": "",
            },
            EDGE_WINDOWS,
            "g920_chrome_windows",
        ),
        (
            {"id": "046d-c262-Logitech G920 Driving Force Racing Wheel", "mapping": ""},
            FIREFOX_WINDOWS,
            "g920_firefox_windows",
        ),
        # a shipped device in a browser without its own profile: the same device's first profile
        (
            {"id": "Logitech G29 Driving Force Racing Wheel (Vendor: 046d Product: c24f)", "mapping": ""},
            SAFARI_MAC,
            "g29_chrome_windows",
        ),
        (
            {"id": "Xbox 360 Controller (XInput STANDARD GAMEPAD)", "mapping": "standard"},
            CHROME_LINUX,
            "standard_gamepad",
        ),
        (
            {"id": "Thrustmaster T300RS Racing wheel (Vendor: 044f Product: b66e)", "mapping": ""},
            CHROME_LINUX,
            None,
        ),
        ({"id": "Logitech G923 (Vendor: 046d Product: c266)", "mapping": ""}, CHROME_LINUX, None),
    ],
)
def test_a_profile_is_picked_from_the_gamepad_id_browser_and_os(modules, pad, agent, profile):
    picked = modules(
        """const env = { browser: profiles.detectBrowser(arg.agent), os: profiles.detectOs(arg.agent) };
        const p = profiles.pickProfile(arg.pad, env);
        return p ? p.name : null;""",
        {"pad": pad, "agent": agent},
    )
    assert picked == profile


def test_gamepad_ids_of_chrome_and_firefox_are_parsed(modules):
    got = modules(
        """return [
          "Logitech G29 Driving Force Racing Wheel (Vendor: 046d Product: c24f)",
          "Xbox Wireless Controller (STANDARD GAMEPAD Vendor: 045e Product: 0b13)",
          "46d-c262-G920 Driving Force Racing Wheel",
          "just a name",
        ].map(profiles.parseGamepadId);"""
    )
    assert got == [
        {"vendor": "046d", "product": "c24f", "name": "Logitech G29 Driving Force Racing Wheel"},
        {"vendor": "045e", "product": "0b13", "name": "Xbox Wireless Controller"},
        {"vendor": "046d", "product": "c262", "name": "G920 Driving Force Racing Wheel"},
        {"vendor": None, "product": None, "name": "just a name"},
    ]


def test_the_linux_profiles_agree_with_the_server_host_wheel_profiles(modules):
    """Chrome and Firefox on Linux number a wheel's axes as SDL does (evdev order)."""
    shipped = modules("return profiles.PROFILES.filter((p) => p.os === 'linux');")
    assert len(shipped) == 4
    for profile in shipped:
        sdl = json.loads((DEVICES / f"logitech_{profile['name'].split('_')[0]}.json").read_text())
        assert profile["steering"]["control"] == {"kind": "axis", "index": sdl["steering_axis"]}
        assert (profile["steering"]["left"], profile["steering"]["right"]) == (
            sdl["steering_left"],
            sdl["steering_right"],
        )
        for pedal in ("throttle", "brake"):
            assert profile[pedal]["control"] == {"kind": "axis", "index": sdl[f"{pedal}_axis"]}
            assert (profile[pedal]["rest"], profile[pedal]["pressed"]) == (
                sdl[f"{pedal}_rest"],
                sdl[f"{pedal}_pressed"],
            )


def test_the_calibration_wizard_finds_each_control_and_refuses_what_did_not_move(modules):
    got = modules(
        """const w = new calibration.CalibrationWizard("some pad", null);
        const pad = (axes, buttons = [0, 0]) => ({ axes, buttons });
        const log = [];
        log.push(w.record(pad([0.02, 0.5, -1, 0])));          // rest: pedals on axis 2 (rest -1) and a button
        log.push(w.record(pad([0.1, 0.5, -1, 0])));           // "left" but the wheel barely moved
        log.push(w.record(pad([0.95, 0.5, -1, 0])));          // left lock is +0.95 on this device
        log.push(w.record(pad([0.6, 0.5, -1, 0])));           // "right" on the left side: refused
        log.push(w.record(pad([-0.9, 0.5, -1, 0])));          // right lock
        log.push(w.record(pad([0.02, 0.5, 1, 0])));           // throttle on axis 2
        log.push(w.record(pad([0.02, 0.5, -1, 0], [0, 1])));  // brake on button 1
        return { log: log.map((r) => r.ok), done: w.done,
                 result: w.result({ invert: false, deadZone: 0.03, pedalDeadZone: 0.01 }) };"""
    )
    assert got["log"] == [True, False, True, False, True, True, True]
    assert got["done"] is True
    assert got["result"] == {
        "device": "gamepad",
        "gamepad_id": "some pad",
        "profile": None,
        "steering": {"control": {"kind": "axis", "index": 0}, "centre": 0.02, "left": 0.95, "right": -0.9},
        "throttle": {"control": {"kind": "axis", "index": 2}, "rest": -1, "pressed": 1},
        "brake": {"control": {"kind": "button", "index": 1}, "rest": 0, "pressed": 1},
        "invert_steering": False,
        "dead_zone": 0.03,
        "pedal_dead_zone": 0.01,
    }
    Calibration.model_validate(got["result"])  # and the server stores what the wizard makes


def test_reconnection_waits_half_a_second_then_doubles_up_to_5_s(modules):
    # A socket to a port that refuses: every attempt drops at once. The page's timer is
    # recorded (and run without the wait) to read the schedule static/README.md promises.
    delays = modules(
        """const { Connection } = await import("/static/js/connection.js");
        const realSetTimeout = window.setTimeout;
        const delays = [];
        return await new Promise((resolve) => {
          window.setTimeout = (fn, ms) => { delays.push(ms); return realSetTimeout(fn, 0); };
          const connection = new Connection("ws://127.0.0.1:9/ws", {
            onDrop(attempt) {
              if (attempt < 7) return;
              connection.close();
              realSetTimeout(() => { window.setTimeout = realSetTimeout; resolve(delays); }, 0);
            },
          });
        });"""
    )
    assert delays == [500, 1000, 2000, 4000, 5000, 5000, 5000]

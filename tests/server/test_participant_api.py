"""The participant's own endpoints and the join page, over HTTP against a real server."""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import httpx
import pytest
import viser

from app.bench.server_load import camera_report
from tests.support.join_page import consent_answer, create_participant, participant_row, wait_for
from tests.support.sockets import connect

TEMPLATE = Path(__file__).resolve().parents[2] / "data" / "consent_template.md"

GAMEPAD = {
    "device": "gamepad",
    "gamepad_id": "Logitech G29 Driving Force Racing Wheel (Vendor: 046d Product: c24f)",
    "profile": "g29_chrome_linux",
    "steering": {"control": {"kind": "axis", "index": 0}, "centre": 0.0, "left": -1.0, "right": 1.0},
    "throttle": {"control": {"kind": "axis", "index": 2}, "rest": 1.0, "pressed": -1.0},
    "brake": {"control": {"kind": "axis", "index": 3}, "rest": 1.0, "pressed": -1.0},
    "invert_steering": False,
    "dead_zone": 0.01,
    "pedal_dead_zone": 0.02,
}


def participant_client(server, token: str) -> httpx.Client:
    return httpx.Client(base_url=server.http, headers={"Authorization": f"Bearer {token}"}, timeout=30)


def test_the_join_page_needs_a_known_token(live_server):
    made = create_participant(live_server, "j01", practice=0, trials_per_controller=1)
    with httpx.Client(base_url=live_server.http) as http:
        page = http.get(made["join_url"])
        assert page.status_code == 200 and page.headers["content-type"].startswith("text/html")
        assert '<script type="module" src="/static/js/join.js">' in page.text
        # without a token (a reload, after the page traded it for a credential): the page signs in itself
        reloaded = http.get("/join")
        assert (
            reloaded.status_code == 200 and '<script type="module" src="/static/js/join.js">' in reloaded.text
        )
        wrong = http.get("/join?token=not-a-token")
        assert wrong.status_code == 403 and "not valid" in wrong.text
        assert http.get("/static/js/join.js").status_code == 200


def test_setup_reports_progress_and_consent_is_recorded_once(live_server):
    made = create_participant(live_server, "c01", practice=2, trials_per_controller=3)
    with participant_client(live_server, made["token"]) as http:
        setup = http.get("/api/me/setup").json()
        assert setup == {
            "id": "c01",
            "status": "new",
            "consent": None,
            "calibration": None,
            "position": 0,
            "trials": 8,
            "practice": 2,
            "practice_total": 2,
            "instructions": None,  # no protocol file: no instruction screens
            "live_view": False,
            "track": {"y_min": 0.65, "y_max": 2.35, "robot_size": 0.3},
            "questionnaire_due": False,
            "keyboard": {"steer_s": 0.6, "centre_s": 0.3, "pedal_s": 0.3, "pedal_release_s": 0.2},
        }
        assert http.put("/api/me/calibration", json=GAMEPAD).status_code == 409  # no consent yet
        assert http.post("/api/me/view").status_code == 409
        form = http.get("/api/me/consent").json()
        template = TEMPLATE.read_bytes()
        assert form["name"] == "consent_template.md" and form["format"] == "markdown"
        assert form["text_sha256"] == hashlib.sha256(template).hexdigest()
        assert form["text"] == template.decode()
        assert "<h2>Ethics approval</h2>" in form["html"]
        sha = form["text_sha256"]
        bad = http.post("/api/me/consent", json={"agree": "yes", "text_sha256": sha})
        assert bad.status_code == 422
        bad = http.post("/api/me/consent", json={"agree": True, "text_sha256": "not-a-hash"})
        assert bad.status_code == 422
        stale = http.post("/api/me/consent", json={"agree": True, "text_sha256": "0" * 64})
        assert stale.status_code == 409 and "another consent text" in stale.json()["detail"]
        assert participant_row(live_server, "c01")["consent"] is None
        given = http.post("/api/me/consent", json={"agree": True, "text_sha256": sha})
        assert given.status_code == 200 and given.json()["status"] == "active"
        again = http.post("/api/me/consent", json={"agree": True, "text_sha256": sha})
        assert again.status_code == 200 and again.json()["consent"] == given.json()["consent"]
        withdraw = http.post("/api/me/consent", json={"agree": False, "text_sha256": sha})
        assert withdraw.status_code == 409 and "withdraw" in withdraw.json()["detail"]
        assert http.get("/api/me/setup").json()["consent"]["given"] is True
    stored = participant_row(live_server, "c01")
    assert stored["status"] == "active" and stored["consent"]["form"] == "consent_template.md"
    assert stored["consent"]["text_sha256"] == hashlib.sha256(template).hexdigest()


def test_a_calibration_is_validated_and_stored(live_server):
    made = create_participant(live_server, "cal01", practice=0, trials_per_controller=1)
    with participant_client(live_server, made["token"]) as http:
        http.post("/api/me/consent", json=consent_answer(http)).raise_for_status()
        saved = http.put("/api/me/calibration", json=GAMEPAD)
        assert saved.status_code == 200
        assert {k: v for k, v in saved.json().items() if k != "saved_at"} == GAMEPAD
        assert {
            k: v for k, v in participant_row(live_server, "cal01")["calibration"].items() if k != "saved_at"
        } == GAMEPAD
        # a device chosen where the saved calibration was not shown (another tab) never replaces it
        blind = http.put("/api/me/calibration", json={"device": "keyboard"})
        assert blind.status_code == 409 and GAMEPAD["gamepad_id"] in blind.json()["detail"]
        stale = http.put(
            "/api/me/calibration?replaces=2020-01-01T00:00:00.000%2B00:00", json={"device": "keyboard"}
        )
        assert stale.status_code == 409
        assert participant_row(live_server, "cal01")["calibration"]["device"] == "gamepad"
        # the same calibration again changes nothing; naming the saved one replaces it
        again = http.put("/api/me/calibration", json=GAMEPAD)
        assert again.status_code == 200 and again.json()["saved_at"] == saved.json()["saved_at"]
        keyboard = http.put(
            "/api/me/calibration", params={"replaces": saved.json()["saved_at"]}, json={"device": "keyboard"}
        )
        assert keyboard.status_code == 200 and keyboard.json()["steering"] is None
        assert participant_row(live_server, "cal01")["calibration"]["device"] == "keyboard"


def _with(path: str, value) -> dict:
    """GAMEPAD with one field (dotted path) replaced; value None deletes it."""
    body = json.loads(json.dumps(GAMEPAD))
    *parents, last = path.split(".")
    target = body
    for key in parents:
        target = target[key]
    if value is None:
        del target[last]
    else:
        target[last] = value
    return body


@pytest.mark.parametrize(
    ("body", "message"),
    [
        (_with("steering.right", -0.5), "opposite sides"),
        (_with("steering.left", -0.02), "at least 0.05"),
        (_with("throttle.pressed", 0.99), "differ from rest"),
        (_with("brake.control", {"kind": "axis", "index": 2}), "three different controls"),
        (_with("brake", None), "steering, throttle and brake"),
        (_with("steering.centre", 1.5), "less than or equal to 1"),
        (_with("dead_zone", 0.9), "less than or equal to 0.5"),
        (_with("throttle.control", {"kind": "slider", "index": 0}), "axis"),
        (_with("steering.control", {"kind": "axis", "index": 64}), "less than or equal to 63"),
        (_with("invert_steering", "no"), "boolean"),
        (_with("profile", "Not A Profile!"), "pattern"),
        ({**GAMEPAD, "extra": 1}, "Extra inputs"),
        ({"device": "keyboard", "steering": GAMEPAD["steering"]}, "keyboard calibration"),
        ({"device": "wheel"}, "gamepad"),
    ],
)
def test_a_bad_calibration_gets_one_clear_422(live_server, body, message):
    made = create_participant(live_server, "bad01", practice=0, trials_per_controller=1)
    with participant_client(live_server, made["token"]) as http:
        http.post("/api/me/consent", json=consent_answer(http)).raise_for_status()
        response = http.put("/api/me/calibration", json=body)
    assert response.status_code == 422
    assert message in json.dumps(response.json()["detail"])
    assert participant_row(live_server, "bad01")["calibration"] is None


def test_nan_in_a_calibration_is_refused(live_server):
    made = create_participant(live_server, "nan01", practice=0, trials_per_controller=1)
    with participant_client(live_server, made["token"]) as http:
        http.post("/api/me/consent", json=consent_answer(http)).raise_for_status()
        text = json.dumps(GAMEPAD).replace('"dead_zone": 0.01', '"dead_zone": NaN')
        response = http.put("/api/me/calibration", content=text, headers={"Content-Type": "application/json"})
    assert response.status_code == 422
    assert response.json()["detail"][0]["input"] == "NaN"  # echoed, as text: a NaN is no JSON number


def test_the_participant_endpoints_need_the_participants_token(live_server):
    with httpx.Client(base_url=live_server.http) as anonymous:
        assert anonymous.get("/api/me/setup").status_code == 401
        assert anonymous.post("/api/me/view", headers={"Authorization": "Bearer nope"}).status_code == 403
    with live_server.client() as experimenter:  # the experimenter's token is no participant's
        assert experimenter.put("/api/me/calibration", json={"device": "keyboard"}).status_code == 403


def test_a_view_pairing_names_a_fresh_path_on_the_server_s_own_port(live_server_factory):
    server = live_server_factory(viser=True)
    made = create_participant(server, "v01", practice=0, trials_per_controller=1)
    with participant_client(server, made["token"]) as http:
        http.post("/api/me/consent", json=consent_answer(http)).raise_for_status()
        first, second = http.post("/api/me/view").json(), http.post("/api/me/view").json()
        assert http.get("/api/me/setup").json()["live_view"] is True
        health = http.get("/health").json()
    assert server.state.viz.port == health["viser_port"] and "viser_port" not in first
    assert first["path"].startswith("/view/ws/") and first["path"] != second["path"]
    assert first["client_path"] == "/viser-client/"
    assert made["token"] not in first["path"]
    # a Viser client that opens the path at once, on the server's port, follows v01
    url = f"ws://127.0.0.1:{server.config.port}{first['path']}"
    with connect(url, subprotocols=[f"viser-v{viser.__version__}"], max_size=None) as viewer:
        viewer.send(camera_report())
        wait_for(lambda: server.state.viz.clients("v01") == 1, timeout=10, what="v01's client")
        assert server.state.viz.view_state("v01") in ("paired", "drawing", "frozen")
    wait_for(lambda: server.state.viz.clients("v01") == 0, timeout=10, what="the client to leave")

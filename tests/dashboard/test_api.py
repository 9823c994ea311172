"""The dashboard's endpoints against a real server whose participant raced both controllers."""

from __future__ import annotations

import socket
import sqlite3

import httpx
import numpy as np
import pytest

from app.server.config import ServerSettings
from app.server.routers.dashboard import public_url
from app.viz.scene import EGO_COLOR, OPPONENT_COLOR, TRAJECTORY_COLORS
from tests.support.viser_file import decode

EXPERIMENTER_ENDPOINTS = [
    ("GET", "/api/settings", None),
    ("GET", "/api/results", None),
    ("GET", "/api/trials/1/telemetry", None),
    ("GET", "/api/trials/1/replay.viser", None),
    ("GET", "/api/studies", None),
    ("POST", "/api/studies", {"opponents": ["level0"], "trials": 1}),
    ("GET", "/api/studies/jobs", None),
    ("GET", "/api/studies/jobs/1", None),
    ("POST", "/api/studies/jobs/1/cancel", None),
    ("GET", "/api/export?format=csv", None),
    ("GET", "/api/export/trials.csv", None),
    ("POST", "/api/participants/p01/link", None),
    ("GET", "/api/dashboard/server", None),
    ("GET", "/api/dashboard/live", None),
    ("GET", "/api/dashboard/trials", None),
]


def db_rows(raced, sql: str, params=()) -> list[sqlite3.Row]:
    conn = sqlite3.connect(raced.server.config.db)
    conn.row_factory = sqlite3.Row
    try:
        return conn.execute(sql, params).fetchall()
    finally:
        conn.close()


def open_human_trial(raced, participant_id: str, *, plan_index: int | None, practice: bool) -> int:
    """Start a human trial of ``participant_id`` straight in the store (mixed, seed 1); its id."""
    return raced.server.state.store.start_trial(
        participant_id=participant_id,
        plan_index=plan_index,
        practice=practice,
        controller="mixed",
        opponent_kind="human",
        seed=1,
        settings=raced.server.state.sessions.settings.to_dict(),
        code_version="test",
        input_source="browser",
    )


def human_trials(raced) -> list[sqlite3.Row]:
    return db_rows(raced, "select * from trials where participant_id = 'p01' order by id")


@pytest.mark.parametrize(("method", "path", "body"), EXPERIMENTER_ENDPOINTS)
def test_every_endpoint_needs_the_experimenter_token(raced, method, path, body):
    with httpx.Client(base_url=raced.server.http, timeout=30) as anonymous:
        assert anonymous.request(method, path, json=body).status_code == 401
        participant = {"Authorization": f"Bearer {raced.participant_token}"}
        assert anonymous.request(method, path, json=body, headers=participant).status_code == 403
        wrong = {"Authorization": "Bearer not-a-token"}
        assert anonymous.request(method, path, json=body, headers=wrong).status_code == 403


def test_the_pages_need_no_token(raced):
    with httpx.Client(base_url=raced.server.http, timeout=30) as anonymous:
        page = anonymous.get("/dashboard")
        assert page.status_code == 200 and "/static/dashboard/main.js" in page.text
        assert anonymous.get("/static/dashboard/main.js").status_code == 200
        client = anonymous.get("/viser-client/")
        assert client.status_code == 200 and "<title>Viser</title>" in client.text
        assert anonymous.get("/viser-client", follow_redirects=False).headers["location"] == "/viser-client/"


def test_settings_are_the_servers(raced):
    settings = raced.http.get("/api/settings").json()
    assert settings["track"] == {"y_min": 0.65, "y_max": 2.35, "robot_size": 0.3}
    assert settings["mixing"]["pc_lim"] == 0.2 and settings["trial"]["dt"] == 0.2


def test_results_count_the_raced_trials(raced):
    trials = human_trials(raced)
    assert [t["status"] for t in trials] == ["finished", "finished"]
    assert {t["controller"] for t in trials} == {"conventional", "mixed"}
    assert trials[0]["seed"] == trials[1]["seed"]  # the plan pairs the two controllers
    data = raced.http.get("/api/results").json()
    rows = {r["controller"]: r for r in data["per_participant"] if r["participant_id"] == "p01"}
    assert set(rows) == {"conventional", "mixed"}
    for trial in trials:
        row = rows[trial["controller"]]
        blocks = trial["outcome"] in ("blocked", "collision")
        assert row["n"] == 1 and row["opponent"] == "human"
        assert row[trial["outcome"]] == 1 and row["blocking"] == int(blocks)
        assert row["blocking_rate"] == float(blocks)
        # Wilson for 1 of 1: (0.2065, 1); for 0 of 1: (0, 0.7935), by hand with z = 1.96
        assert row["ci_low"] == pytest.approx(0.2065 if blocks else 0.0, abs=1e-4)
        assert row["ci_high"] == pytest.approx(1.0 if blocks else 0.7935, abs=1e-4)
    human = next(g for g in data["groups"] if g["group"] == "human")
    assert [c["controller"] for c in human["cells"]] == ["conventional", "mixed"]
    assert [c["paper"]["blocking"] for c in human["cells"]] == [0.795, 0.91]
    person = next(g for g in data["groups"] if g["group"] == "human p01")
    comparison = next(t for t in person["tests"] if t["metric"] == "blocking")
    by_controller = {t["controller"]: t["outcome"] in ("blocked", "collision") for t in trials}
    assert comparison["method"] == "mcnemar" and comparison["pairs"] == 1 and comparison["unpaired"] == 0
    assert (comparison["first"], comparison["second"]) == ("conventional", "mixed")
    assert comparison["only_first"] == int(by_controller["conventional"] and not by_controller["mixed"])
    assert comparison["only_second"] == int(by_controller["mixed"] and not by_controller["conventional"])
    assert comparison["p_value"] == 1.0  # one pair can never be evidence


def test_results_of_an_unknown_study_are_refused(raced):
    assert raced.http.get("/api/results?study_id=999").status_code == 404
    assert raced.http.get("/api/results?study_id=0").status_code == 422
    assert raced.http.get("/api/results?study_id=abc").status_code == 422


def test_telemetry_of_a_human_trial_is_what_is_stored(raced):
    trial = human_trials(raced)[0]
    data = raced.http.get(f"/api/trials/{trial['id']}/telemetry").json()
    assert data["source"] == "stored" and data["trial"]["id"] == trial["id"]
    stored = db_rows(raced, "select * from ticks where trial_id = ? order by step", (trial["id"],))
    assert len(data["ticks"]) == len(stored) == trial["steps"]
    for got, row in zip(data["ticks"], stored, strict=True):
        assert got["ego_x"] == row["ego_x"] and got["opponent_y"] == row["opponent_y"]
    assert len(data["decisions"]) == trial["decision_count"]
    assert all(len(d["mixed"]) == 25 and len(d["belief"]) == 3 for d in data["decisions"])
    assert raced.http.get("/api/trials/999999/telemetry").status_code == 404
    assert raced.http.get("/api/trials/x/telemetry").status_code == 422


def test_replay_of_a_human_trial_draws_its_telemetry(raced):
    trial = human_trials(raced)[1]
    response = raced.http.get(f"/api/trials/{trial['id']}/replay.viser")
    assert response.status_code == 200 and response.headers["content-type"] == "application/octet-stream"
    recording = decode(response.content)
    ticks = db_rows(raced, "select * from ticks where trial_id = ? order by step", (trial["id"],))
    decisions = raced.http.get(f"/api/trials/{trial['id']}/telemetry").json()["decisions"]
    # one frame per step of race time, from the start state to the last tick
    assert recording.duration_s == pytest.approx(ticks[-1]["t"], abs=1e-9)
    ego = [m["position"] for _, m in recording.named("SetPositionMessage", "/race/ego")]
    assert len(ego) == len(ticks) + 1
    for position, tick in zip(ego[1:], ticks, strict=True):
        assert position[:2] == [tick["ego_x"], tick["ego_y"]]
    opponent = [m["position"] for _, m in recording.named("SetPositionMessage", "/race/opponent")]
    assert opponent[-1][:2] == [ticks[-1]["opponent_x"], ticks[-1]["opponent_y"]]
    boxes = {m["name"]: m["props"] for _, m in recording.messages if m["type"] == "BoxMessage"}
    assert boxes["/race/ego"]["color"] == list(EGO_COLOR)
    assert boxes["/race/opponent"]["color"] == list(OPPONENT_COLOR)
    assert boxes["/race/ego"]["dimensions"][:2] == [0.3, 0.3]
    # the three references as they were at every decision, in the paper's colours
    for name, color in TRAJECTORY_COLORS.items():
        drawn = recording.named("LineSegmentsMessage", f"/race/{name}")
        assert len(drawn) == len(decisions)
        for (t, message), decision in zip(drawn, decisions, strict=True):
            assert t == pytest.approx(decision["t"], abs=1e-9)
            points = recording.array(message["props"]["points"]).reshape(-1, 2, 3)
            expected = np.asarray(decision[name])
            np.testing.assert_allclose(points[:, 0, :2], expected[:-1], atol=1e-5)
            np.testing.assert_allclose(points[-1, 1, :2], expected[-1], atol=1e-5)
            colors = recording.array(message["props"]["colors"]).reshape(-1, 3)
            assert (colors == np.asarray(color)).all()
    again = raced.http.get(f"/api/trials/{trial['id']}/replay.viser")
    assert again.content == response.content


def test_replay_without_telemetry_is_refused(raced):
    store = raced.server.state.store
    trial_id = open_human_trial(raced, "p01", plan_index=None, practice=True)
    store.abort_trial(trial_id, "test: no ticks").result()
    response = raced.http.get(f"/api/trials/{trial_id}/replay.viser")
    assert response.status_code == 409 and "no telemetry" in response.json()["detail"]
    assert raced.http.get("/api/trials/999999/replay.viser").status_code == 404


def test_export_endpoints_refuse_what_they_do_not_know(raced):
    bad = raced.http.get("/api/export?format=xml")
    assert (
        bad.status_code == 422 and bad.json()["detail"] == "unknown export format 'xml'; choose csv or json"
    )
    tables = raced.http.get("/api/export?format=csv&tables=trials,secrets")
    assert tables.status_code == 422 and "unknown table(s) secrets" in tables.json()["detail"]
    for name in ("credentials.csv", "trials.xml", "trials", "../racelab.db"):
        assert raced.http.get(f"/api/export/{name}").status_code == 404, name
    dictionary = raced.http.get("/api/export/data_dictionary.json")
    assert dictionary.status_code == 200
    assert {
        "table": "ticks",
        "column": "ego_x",
        "meaning": "ego centre x (along the track) after the step [m]",
    } in (dictionary.json())


def test_delete_needs_the_id_repeated_and_removes_every_trial(raced):
    http = raced.http
    assert http.post("/api/participants", json={"id": "gone", "trials_per_controller": 1}).status_code == 201
    store = raced.server.state.store
    trial_id = open_human_trial(raced, "gone", plan_index=0, practice=False)
    store.add_ticks(trial_id, [{"step": 0, "t": 0.2, "ego_x": 0.1}])
    store.abort_trial(trial_id, "test").result()
    assert http.delete("/api/participants/gone").status_code == 400
    assert http.delete("/api/participants/gone?confirm=other").status_code == 400
    assert http.delete("/api/participants/gone?confirm=gone").json() == {"deleted": "gone"}
    store.flush()
    assert db_rows(raced, "select count(*) from trials where participant_id = 'gone'")[0][0] == 0
    assert db_rows(raced, "select count(*) from ticks where trial_id = ?", (trial_id,))[0][0] == 0


def test_join_links_default_to_the_address_the_server_listens_on(raced):
    info = raced.http.get("/api/dashboard/server").json()
    assert info["public_url"] == raced.server.http  # 127.0.0.1 and the port, as the test server binds
    assert info["lateness_target_ms"] == {"p99": 20.0, "max": 50.0}
    assert info["controllers"][:2] == ["conventional", "mixed"]


@pytest.mark.parametrize(
    ("host", "public", "expected"),
    [
        ("127.0.0.1", None, "http://127.0.0.1:8000"),
        ("0.0.0.0", None, f"http://{socket.gethostname()}:8000"),
        ("::1", None, "http://[::1]:8000"),
        ("0.0.0.0", "https://lab.example.org/racelab/", "https://lab.example.org/racelab"),
    ],
)
def test_public_url_of_a_server(host, public, expected):
    config = ServerSettings(host=host, port=8000, public_url=public)
    assert public_url(config) == expected


def test_a_public_url_must_be_http(tmp_path):
    for bad in ("ftp://lab", "lab-pc:8000", "http://lab pc", "http://lab/?token=1"):
        with pytest.raises(ValueError, match="public_url"):
            ServerSettings(public_url=bad)


def test_the_live_answer_between_trials_names_the_next_trial_and_the_last_outcome(raced):
    data = raced.http.get("/api/dashboard/live").json()
    (card,) = [c for c in data["sessions"] if c["participant_id"] == "p01"]
    assert card["phase"] == "done" and card["now"] is None and card["next"] is None  # both trials raced
    last = [t for t in human_trials(raced) if t["status"] != "running"][-1]
    assert card["last"]["id"] == last["id"] and card["last"]["outcome"] == last["outcome"]
    # the lateness is of the session's last race (other tests add trials straight in the store)
    sql = "select count(*) from ticks where trial_id = (select max(trial_id) from ticks)"
    (ticks,) = db_rows(raced, sql)[0]
    assert card["lateness"]["of"] == "last" and card["lateness"]["ticks"] == ticks > 0
    assert data["racing"] == [] and data["study"] is None


def test_the_trial_list_filters_in_sql_and_refuses_bad_filters(raced):
    trials = human_trials(raced)
    mine = raced.http.get("/api/dashboard/trials", params={"participant_id": "p01"}).json()
    assert [t["id"] for t in mine["trials"]] == [t["id"] for t in reversed(trials)]
    assert "settings" not in mine["trials"][0] and "p01" in mine["choices"]["participants"]
    outcome = trials[0]["outcome"]
    same = raced.http.get(
        "/api/dashboard/trials", params={"participant_id": "p01", "outcome": outcome}
    ).json()
    assert same["total"] == sum(t["outcome"] == outcome for t in trials)
    started = trials[0]["started_at"]
    after = raced.http.get("/api/dashboard/trials", params={"participant_id": "p01", "started_from": started})
    assert after.json()["total"] == len(trials)
    before = raced.http.get(
        "/api/dashboard/trials", params={"participant_id": "p01", "started_before": started}
    )
    assert before.json()["total"] == 0
    for bad in (
        {"started_from": "2026-01-01T00:00:00"},
        {"outcome": "won"},
        {"study_id": 0},
        {"controller": "a b"},
    ):
        answer = raced.http.get("/api/dashboard/trials", params=bad)
        assert answer.status_code == 422, bad
    assert (
        "time zone"
        in raced.http.get("/api/dashboard/trials", params={"started_from": "2026-01-01T00:00"}).text
    )

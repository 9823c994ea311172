"""Questionnaires between races on a real uvicorn server, a real WebSocket and a real SQLite file.

A participant races a trial; the session then stays in phase 'questionnaire' (no start) until
every item is answered over ``POST /api/me/answers``; wrong answers get one 4xx and store
nothing; ``GET /api/me/questionnaire`` resumes at the first unanswered item; at the end the
'end' questionnaire comes before 'done'.
"""

from __future__ import annotations

import json
import sqlite3
from pathlib import Path

import httpx

from tests.support.live import LiveServer, give_consent, server_config
from tests.support.sockets import connect

QUESTIONNAIRES = """
questionnaires:
  - id: after
    title: About that race
    when: after_trial
    items:
      - {id: calm, kind: likert, text: 'I felt calm.', points: 5, anchors: ['No', 'Yes']}
      - {id: effort, kind: slider, text: 'How hard did you work?', anchors: [Very low, Very high], step: 5}
      - {id: side, kind: choice, text: 'Where did you try to pass?', options: [Left, Right, Did not try]}
      - {id: notes, kind: text, text: 'Anything else?', required: false, max_length: 20}
  - id: final
    title: At the end
    when: end
    items:
      - {id: again, kind: likert, text: 'I would race again.', points: 7, anchors: ['No', 'Yes']}
"""


def start_server(tmp_path: Path) -> LiveServer:
    spec = tmp_path / "q.yaml"
    spec.write_text(QUESTIONNAIRES)
    config = server_config(tmp_path, questionnaires=spec, settings_overrides=["trial.duration_s=3"])
    return LiveServer(config).__enter__()


def race_until_questionnaire(ws, trial: int) -> list[dict]:
    """Start trial ``trial`` (1-based) and drive full throttle until the session leaves the race."""
    states = []
    seq = 0
    ws.send(json.dumps({"type": "start"}))
    while True:
        message = json.loads(ws.recv(timeout=60))
        if message["type"] != "state":
            continue
        states.append(message)
        if message["phase"] in ("countdown", "running"):
            seq += 1
            ws.send(
                json.dumps(
                    {
                        "type": "input",
                        "seq": seq,
                        "t_client": seq * 16.7,
                        "steering": 0.0,
                        "throttle": 1.0,
                        "brake": 0.0,
                    }
                )
            )
        if message["phase"] == "questionnaire":
            assert any(s["phase"] == "finished" and s["trial"] == trial for s in states)
            return states


def next_state(ws, phase: str) -> dict:
    while True:
        message = json.loads(ws.recv(timeout=30))
        if message["type"] == "state" and message["phase"] == phase:
            return message


def answer(http: httpx.Client, due: dict, item: str, value, duration_s: float = 0.5) -> httpx.Response:
    return http.post(
        "/api/me/answers",
        json={
            "questionnaire_id": due["questionnaire_id"],
            "questionnaire_sha256": due["questionnaire_sha256"],
            "after_index": due["after_index"],
            "item_id": item,
            "value": value,
            "duration_s": duration_s,
        },
    )


def stored(server: LiveServer) -> list[sqlite3.Row]:
    server.state.store.flush()
    db = sqlite3.connect(server.config.db)
    db.row_factory = sqlite3.Row
    return db.execute("select * from answers order by id").fetchall()


def test_questionnaires_block_the_next_race_store_checked_answers_and_resume(tmp_path):
    server = start_server(tmp_path)
    try:
        with server.client() as admin:
            made = admin.post(
                "/api/participants", json={"id": "q01", "practice": 0, "trials_per_controller": 1}
            )
        assert made.status_code == 201, made.text
        token = give_consent(server.http, made.json()["token"])
        plan = made.json()["plan"]["trials"]
        http = httpx.Client(base_url=server.http, headers={"Authorization": f"Bearer {token}"}, timeout=30)
        assert http.get("/api/me/questionnaire").json() == {"due": None}
        with connect(f"{server.ws}?token={token}") as ws:
            assert json.loads(ws.recv(timeout=30))["phase"] == "ready"
            race_until_questionnaire(ws, trial=1)
            ws.send(json.dumps({"type": "start"}))  # refused: the questionnaire comes first
            refusal = json.loads(ws.recv(timeout=30))
            assert refusal == {"type": "error", "message": "cannot start now: the session is questionnaire"}
            assert http.get("/api/me/setup").json()["questionnaire_due"] is True

            due = http.get("/api/me/questionnaire").json()["due"]
            assert (due["questionnaire_id"], due["after_index"], due["next_item"]) == ("after", 0, "calm")
            assert [i["id"] for i in due["items"]] == ["calm", "effort", "side", "notes"]
            assert "controller" not in json.dumps(due)

            # every wrong answer: one 4xx naming the problem, nothing stored
            wrong = [
                (answer(http, due, "mood", 3), 422, "has no item 'mood'"),
                (answer(http, due, "calm", 6), 422, "from 1 to 5"),
                (answer(http, due, "calm", 2.5), 422, "from 1 to 5"),
                (answer(http, due, "calm", True), 422, "value"),
                (answer(http, due, "calm", "3"), 422, "from 1 to 5"),
                (answer(http, due, "effort", 101), 422, "from 0 to 100"),
                (answer(http, due, "effort", 52), 422, "steps of 5"),
                (answer(http, due, "side", "Up"), 422, "takes one of"),
                (answer(http, due, "notes", "x" * 21), 422, "at most 20 characters"),
                (answer(http, due, "calm", None), 422, "needs an answer"),
                (answer(http, due, "calm", 3, duration_s=3600), 422, "longer than"),
                (answer(http, {**due, "after_index": 1}, "calm", 3), 409, "after trial 1"),
                (answer(http, {**due, "questionnaire_sha256": "0" * 64}, "calm", 3), 409, "has changed"),
            ]
            nan = http.post(
                "/api/me/answers",
                content=json.dumps({**json.loads(answer_body(due, "effort", 50)), "value": 0}).replace(
                    '"value": 0', '"value": NaN'
                ),
                headers={"Content-Type": "application/json"},
            )
            wrong.append((nan, 422, ""))
            for response, status, text in wrong:
                assert response.status_code == status, response.text
                assert text in response.text
            assert stored(server) == []

            # answered one at a time; the server says where to go on (a reload resumes there)
            first = answer(http, due, "calm", 4, duration_s=1.25)
            assert first.status_code == 200, first.text
            assert first.json()["due"]["next_item"] == "effort"
            assert http.get("/api/me/questionnaire").json()["due"]["next_item"] == "effort"
            assert answer(http, due, "calm", 5).status_code == 409  # answered already
            assert answer(http, due, "effort", 35).status_code == 200
            assert answer(http, due, "side", "Right").status_code == 200
            last = answer(http, due, "notes", None)  # optional: skipped
            assert last.status_code == 200 and last.json()["due"] is None
            ready = next_state(ws, "ready")
            assert ready["trial"] == 2

            race_until_questionnaire(ws, trial=2)
            due = http.get("/api/me/questionnaire").json()["due"]
            assert (due["questionnaire_id"], due["after_index"]) == ("after", 1)
            for item, value in (("calm", 2), ("effort", 100), ("side", "Did not try"), ("notes", " 42 ")):
                assert answer(http, due, item, value).status_code == 200
            end = http.get("/api/me/questionnaire").json()["due"]
            assert (end["questionnaire_id"], end["after_index"], end["remaining"]) == ("final", 1, 1)
            assert server.state.store.get_participant("q01")["status"] == "active"
            assert answer(http, end, "again", 7).json()["due"] is None
            next_state(ws, "done")
        server.state.store.flush()  # the session queued the status before it said 'done'
        assert server.state.store.get_participant("q01")["status"] == "done"

        rows = stored(server)
        trials = {
            t["plan_index"]: t for t in server.state.store.list_trials("q01") if t["status"] == "finished"
        }
        expected = [
            ("after", 0, "calm", 4.0, None, plan[0]["controller"], trials[0]["id"]),
            ("after", 0, "effort", 35.0, None, plan[0]["controller"], trials[0]["id"]),
            ("after", 0, "side", None, "Right", plan[0]["controller"], trials[0]["id"]),
            ("after", 0, "notes", None, None, plan[0]["controller"], trials[0]["id"]),
            ("after", 1, "calm", 2.0, None, plan[1]["controller"], trials[1]["id"]),
            ("after", 1, "effort", 100.0, None, plan[1]["controller"], trials[1]["id"]),
            ("after", 1, "side", None, "Did not try", plan[1]["controller"], trials[1]["id"]),
            ("after", 1, "notes", None, "42", plan[1]["controller"], trials[1]["id"]),
            ("final", 1, "again", 7.0, None, None, None),
        ]
        got = [
            (
                r["questionnaire_id"],
                r["after_index"],
                r["item_id"],
                r["value_number"],
                r["value_text"],
                r["controller"],
                r["trial_id"],
            )
            for r in rows
        ]
        assert got == expected
        assert rows[0]["duration_s"] == 1.25 and rows[0]["occasion"] == "after_trial"
        assert rows[-1]["occasion"] == "end"
        with server.client() as admin:  # the results view: each item's mean per controller
            results = admin.get("/api/results").json()["questionnaires"]
        after = next(q for q in results["questionnaires"] if q["questionnaire_id"] == "after")
        calm = next(i for i in after["items"] if i["id"] == "calm")
        means = {c["controller"]: c["mean"] for c in calm["per_controller"]}
        assert means == {plan[0]["controller"]: 4.0, plan[1]["controller"]: 2.0}
        definitions = {d["questionnaire_id"]: d for d in server.state.store.list_questionnaires()}
        assert {r["questionnaire_sha256"] for r in rows} == {
            definitions["after"]["sha256"],
            definitions["final"]["sha256"],
        }
    finally:
        server.__exit__(None, None, None)


def answer_body(due: dict, item: str, value) -> str:
    return json.dumps(
        {
            "questionnaire_id": due["questionnaire_id"],
            "questionnaire_sha256": due["questionnaire_sha256"],
            "after_index": due["after_index"],
            "item_id": item,
            "value": value,
            "duration_s": 0.5,
        }
    )


def test_a_restarted_server_resumes_the_questionnaire_at_the_first_unanswered_item(tmp_path):
    server = start_server(tmp_path)
    try:
        with server.client() as admin:
            made = admin.post(
                "/api/participants", json={"id": "q02", "practice": 0, "trials_per_controller": 1}
            )
        token = give_consent(server.http, made.json()["token"])
        http = httpx.Client(base_url=server.http, headers={"Authorization": f"Bearer {token}"}, timeout=30)
        with connect(f"{server.ws}?token={token}") as ws:
            json.loads(ws.recv(timeout=30))
            race_until_questionnaire(ws, trial=1)
        due = http.get("/api/me/questionnaire").json()["due"]
        assert answer(http, due, "calm", 1).status_code == 200
        assert answer(http, due, "effort", 0).status_code == 200
    finally:
        server.__exit__(None, None, None)
    again = LiveServer(server.config).__enter__()
    try:
        http = httpx.Client(base_url=again.http, headers={"Authorization": f"Bearer {token}"}, timeout=30)
        due = http.get("/api/me/questionnaire").json()["due"]
        assert (due["questionnaire_id"], due["after_index"], due["next_item"]) == ("after", 0, "side")
        assert due["answered"] == ["calm", "effort"]
        with connect(f"{again.ws}?token={token}") as ws:
            assert json.loads(ws.recv(timeout=30))["phase"] == "questionnaire"
            assert answer(http, due, "side", "Left").status_code == 200
            assert answer(http, due, "notes", "ok").status_code == 200
            assert next_state(ws, "ready")["trial"] == 2
    finally:
        again.__exit__(None, None, None)

"""Claims of app/server/README.md that no other test checks, each against a real server."""

from __future__ import annotations

import asyncio
import json
import sqlite3

import websockets

from tests.support.driver import SHORT_TRIALS, drive
from tests.support.live import give_consent


def new_participant(server, pid: str) -> str:
    with server.client() as http:
        created = http.post("/api/participants", json={"id": pid, "practice": 0, "trials_per_controller": 1})
        assert created.status_code == 201, created.text
        return give_consent(server.http, created.json()["token"])


def test_a_backlog_within_the_budget_is_taken_and_a_flood_past_it_closes_the_socket(live_server):
    token = new_participant(live_server, "flood")

    async def send_at_once(ws, first: int, count: int) -> None:
        for seq in range(first, first + count):  # valid inputs, sent within a few ms
            message = {"type": "input", "seq": seq, "t_client": seq, "steering": 0.0, "throttle": 0.5}
            await ws.send(json.dumps(message | {"brake": 0.0}))

    async def flood() -> tuple[list[dict], int, str]:
        async with websockets.connect(f"{live_server.ws}?token={token}") as ws:
            assert json.loads(await ws.recv())["phase"] == "ready"
            await asyncio.sleep(1.0)  # a quiet second: the budget is full (480)
            await send_at_once(ws, 1, 200)  # a stalled page's backlog: all taken, no error
            await ws.send(json.dumps({"type": "ping"}))
            answers = [json.loads(await asyncio.wait_for(ws.recv(), timeout=5))]
            await send_at_once(ws, 201, 700)  # 280 left in the budget: the rest is dropped
            try:
                while True:
                    answers.append(json.loads(await asyncio.wait_for(ws.recv(), timeout=2)))
            except TimeoutError:
                return answers, 0, ""
            except websockets.ConnectionClosed as closed:
                return answers, closed.rcvd.code, closed.rcvd.reason

    answers, code, reason = asyncio.run(flood())
    assert answers[0] == {"type": "pong"}  # the 200 went in without an error
    errors = [a["message"] for a in answers if a["type"] == "error"]
    assert errors == ["more than 120 messages per second from this participant; dropping"]
    # a socket that goes on past the budget is closed (tests/server/test_faults.py floods one)
    assert code in (0, 1008)
    assert live_server.state.sessions.sessions["flood"].budget.dropped >= 120


def test_a_socket_closed_during_the_countdown_stores_nothing_and_the_plan_stays(live_server_factory):
    server = live_server_factory(countdown_s=30.0)
    token = new_participant(server, "early")

    async def start_then_leave() -> None:
        async with websockets.connect(f"{server.ws}?token={token}") as ws:
            assert json.loads(await ws.recv())["phase"] == "ready"
            await ws.send(json.dumps({"type": "start"}))
            while json.loads(await asyncio.wait_for(ws.recv(), timeout=10))["phase"] != "countdown":
                pass

    async def come_back() -> dict:
        async with websockets.connect(f"{server.ws}?token={token}") as ws:
            return json.loads(await ws.recv())

    asyncio.run(start_then_leave())
    session = server.state.sessions.sessions["early"]
    for _ in range(200):  # the countdown notices the abort at its next tick
        if session.phase == "ready":
            break
        asyncio.run(asyncio.sleep(0.05))
    again = asyncio.run(come_back())
    assert (
        again["phase"] == "ready" and again["trial"] == 1 and again["aborted"] == "participant disconnected"
    )
    server.state.store.flush()
    db = sqlite3.connect(server.config.db)
    assert db.execute("select count(*) from trials where participant_id = 'early'").fetchone()[0] == 0
    assert db.execute("select plan_position from participants where id = 'early'").fetchone()[0] == 0


def test_patch_changes_notes_and_status_only(live_server):
    new_participant(live_server, "p20")
    with live_server.client() as http:
        changed = http.patch("/api/participants/p20", json={"notes": "left-handed", "status": "withdrawn"})
        assert changed.status_code == 200, changed.text
        assert (changed.json()["notes"], changed.json()["status"]) == ("left-handed", "withdrawn")
        again = http.get("/api/participants/p20").json()
        assert (again["notes"], again["status"]) == ("left-handed", "withdrawn")
        assert http.patch("/api/participants/p20", json={"status": "winning"}).status_code == 422
        assert http.patch("/api/participants/p20", json={"plan_position": 3}).status_code == 422
        assert http.patch("/api/participants/nobody", json={"notes": "x"}).status_code == 404
    db = sqlite3.connect(live_server.config.db)
    row = db.execute("select notes, status, plan_position from participants where id = 'p20'").fetchone()
    assert row == ("left-handed", "withdrawn", 0)


def test_trials_are_listed_and_read_with_their_ticks_and_decisions(live_server_factory):
    server = live_server_factory(settings_overrides=SHORT_TRIALS)
    token = new_participant(server, "p21")
    log = asyncio.run(drive(f"{server.ws}?token={token}"))
    server.state.store.flush()
    with server.client() as http:
        listed = http.get("/api/trials", params={"participant_id": "p21"}).json()
        assert len(listed) == 1 and listed[0]["status"] == "finished"
        assert http.get("/api/trials", params={"status": "aborted", "participant_id": "p21"}).json() == []
        assert http.get("/api/trials", params={"status": "lost"}).status_code == 422
        trial = http.get(f"/api/trials/{listed[0]['id']}").json()
        assert http.get("/api/trials/999999").status_code == 404
    finished = next(s for s in log.states if s["phase"] == "finished")
    assert trial["outcome"] == finished["outcome"]
    steps = round(trial["time_s"] / 0.2)
    assert [t["step"] for t in trial["ticks"]] == list(range(steps))
    assert [d["step"] for d in trial["decisions"]] == list(range(0, steps, 5))
    db = sqlite3.connect(server.config.db)
    assert db.execute("select count(*) from ticks where trial_id = ?", (trial["id"],)).fetchone()[0] == steps


def test_settings_are_the_servers_own(live_server_factory):
    server = live_server_factory(settings_overrides=["opponent.v_max=0.65", "mixing.pc_lim=0.3"])
    with server.client() as http:
        settings = http.get("/api/settings").json()
    assert settings["opponent"]["v_max"] == 0.65 and settings["mixing"]["pc_lim"] == 0.3
    assert settings["ego"]["v_max"] == 0.60  # the rest: the defaults


def test_participants_created_in_turn_alternate_their_first_controller(live_server):
    with live_server.client() as http:
        plans = [
            http.post(
                "/api/participants", json={"id": f"c{n}", "practice": 0, "trials_per_controller": 2}
            ).json()["plan"]
            for n in range(4)
        ]
    assert [p["first"] for p in plans] == ["conventional", "mixed", "conventional", "mixed"]
    assert [p["trials"][0]["controller"] for p in plans] == [p["first"] for p in plans]
    # each gets its own start seeds (the plan's seed defaults to the participant's number)
    assert len({tuple(t["seed"] for t in p["trials"]) for p in plans}) == 4

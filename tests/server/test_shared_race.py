"""Shared races of several participants (``/api/races``): real uvicorn, one real WebSocket client per
participant, read back from the SQLite file."""

from __future__ import annotations

import asyncio
import json
import sqlite3
from collections.abc import Awaitable, Callable
from dataclasses import dataclass, field

import pytest
import websockets

from tests.support.live import give_consent

SHORT = ["trial.duration_s=4"]
"""Races of at most 4 s (20 steps)."""


@dataclass
class Client:
    """One participant's page: the input it answers every countdown and running state with, and
    (``leave_at``) the race time [s] at which it closes its socket."""

    url: str
    steering: float
    throttle: float
    leave_at: float | None = None
    leave_in_countdown: bool = False
    until: Callable[[dict], bool] | None = None
    """Also back to the caller (the socket stays open until then) once a state satisfies it."""
    states: list[dict] = field(default_factory=list)
    sent: list[dict] = field(default_factory=list)

    async def run(self, pressed: asyncio.Event, go: asyncio.Event) -> None:
        async with websockets.connect(self.url) as ws:
            self.states.append(json.loads(await ws.recv()))
            await go.wait()
            await ws.send(json.dumps({"type": "start"}))
            pressed.set()
            while True:
                state = json.loads(await asyncio.wait_for(ws.recv(), timeout=30))
                assert state["type"] == "state", state
                self.states.append(state)
                if self.leave_at is not None and state["phase"] == "running" and state["t"] >= self.leave_at:
                    return  # the page goes mid-race
                if self.leave_in_countdown and state["phase"] == "countdown":
                    return
                if self.until is not None and self.until(state):
                    return
                if state["phase"] in ("countdown", "running"):
                    message = {
                        "type": "input",
                        "seq": len(self.sent) + 1,
                        "t_client": len(self.sent) * 16.7,
                        "steering": self.steering,
                        "throttle": self.throttle,
                        "brake": 0.0,
                    }
                    await ws.send(json.dumps(message))
                    self.sent.append(message | {"phase": state["phase"]})
                if state["phase"] in ("ready", "done") and not state["shared"]:
                    return  # back to their own plan


def participants(server, *ids: str) -> list[str]:
    """Consenting participants; their join tokens."""
    tokens = []
    with server.client() as http:
        for pid in ids:
            made = http.post("/api/participants", json={"id": pid, "practice": 0, "trials_per_controller": 1})
            assert made.status_code == 201, made.text
            tokens.append(give_consent(server.http, made.json()["token"]))
    return tokens


async def race_together(
    server, clients: list[Client], body: dict, during: Callable[[int], Awaitable[None]] | None = None
) -> dict:
    """Connect every client, make the shared race, press Start one after the other; ``during(race
    id)`` runs beside the race."""
    gos = [asyncio.Event() for _ in clients]
    pressed = [asyncio.Event() for _ in clients]
    tasks = [asyncio.create_task(c.run(p, g)) for c, p, g in zip(clients, pressed, gos, strict=True)]
    while not all(c.states for c in clients):
        await asyncio.sleep(0.01)
    with server.client() as http:
        made = await asyncio.to_thread(http.post, "/api/races", json=body)
    assert made.status_code == 201, made.text
    for go, done in zip(gos, pressed, strict=True):
        go.set()
        await done.wait()
        await asyncio.sleep(0.05)  # the next one presses after the server told this one to wait
    beside = [during(made.json()["id"])] if during is not None else []
    await asyncio.wait_for(asyncio.gather(*tasks, *beside), timeout=60)
    return made.json()


def test_two_participants_and_a_simulated_chaser_race_one_shared_race(live_server_factory):
    server = live_server_factory(settings_overrides=SHORT)
    tokens = participants(server, "p01", "p02")
    clients = [
        Client(f"{server.ws}?token={tokens[0]}", steering=0.0, throttle=1.0),
        Client(f"{server.ws}?token={tokens[1]}", steering=0.25, throttle=0.5),
    ]
    made = asyncio.run(
        race_together(
            server,
            clients,
            {"participants": ["p01", "p02"], "race": "human+human+level1", "controller": "mixed"},
        )
    )
    assert [(m["participant_id"], m["chaser"]) for m in made["members"]] == [("p01", 1), ("p02", 2)]
    server.state.store.flush()

    first, second = clients
    # the first to press waits for the other; then one countdown for both
    assert any(s["phase"] == "ready" and s["waiting_for"] == 1 for s in first.states)
    countdowns = [[s["countdown"] for s in c.states if s["phase"] == "countdown"] for c in clients]
    assert countdowns[0] == countdowns[1] and countdowns[0][0] > 0
    for own, client in enumerate(clients):
        running = [s for s in client.states if s["phase"] == "running"]
        assert running and all(s["shared"] and s["trials"] == 1 for s in running)
        assert all(len(s["chasers"]) == 3 and s["own_chaser"] == own for s in running)
        assert all(
            (s["opponent"]["x"], s["opponent"]["y"]) == (s["chasers"][own]["x"], s["chasers"][own]["y"])
            for s in running
        )
        assert client.states[-1]["shared"] is False  # back to the plan, at its first trial
        assert client.states[-1]["trial"] == 1 and client.states[-1]["trials"] == 2

    db = sqlite3.connect(server.config.db)
    db.row_factory = sqlite3.Row
    (trial,) = db.execute("SELECT * FROM trials").fetchall()
    assert trial["status"] == "finished" and trial["participant_id"] == "p01" and trial["plan_index"] is None
    assert trial["opponent_kind"] == "human+human+level1"
    chasers = db.execute("SELECT * FROM trial_chasers ORDER BY chaser").fetchall()
    assert [(c["kind"], c["participant_id"]) for c in chasers] == [
        ("human", "p01"),
        ("human", "p02"),
        ("level1", None),
    ]
    assert all(c["outcome"] in ("passed", "blocked", "collision", "chaser_collision") for c in chasers)
    assert [c["dropped_s"] for c in chasers] == [None, None, None]
    # every input each page sent in the countdown and the race is stored, as theirs
    for pid, client in zip(("p01", "p02"), clients, strict=True):
        stored = db.execute(
            "SELECT seq, steering, throttle FROM inputs WHERE trial_id = ? AND participant_id = ? ORDER BY n",
            [trial["id"], pid],
        ).fetchall()
        sent = [(m["seq"], m["steering"], m["throttle"]) for m in client.sent]
        assert [tuple(r) for r in stored] == sent[: len(stored)] and len(stored) >= len(sent) - 1
    # each tick: both participants' robots moved with their own input
    ticks = db.execute("SELECT * FROM ticks WHERE trial_id = ? ORDER BY step", [trial["id"]]).fetchall()
    assert len(ticks) == trial["steps"] > 0
    for tick in ticks:
        robots = json.loads(tick["chasers"])
        assert robots[0][6:] == [0.0, 1.0, 0.0, 0] and robots[1][6:] == [0.25, 0.5, 0.0, 0]
        assert robots[2][6:] == [None] * 4
        assert robots[0][:2] == [tick["opponent_x"], tick["opponent_y"]]  # the first one's robot
    with server.client() as http:
        for pid in ("p01", "p02"):
            assert http.get(f"/api/participants/{pid}").json()["plan_position"] == 0
        assert http.get("/api/races").json() == []


def test_a_participant_who_leaves_mid_race_gets_the_released_input_and_is_marked(live_server_factory):
    server = live_server_factory(settings_overrides=SHORT)
    tokens = participants(server, "a1", "a2")
    clients = [
        Client(f"{server.ws}?token={tokens[0]}", steering=0.0, throttle=1.0),
        Client(f"{server.ws}?token={tokens[1]}", steering=0.0, throttle=1.0, leave_at=1.0),
    ]
    asyncio.run(race_together(server, clients, {"participants": ["a1", "a2"], "race": "human+human"}))
    server.state.store.flush()
    db = sqlite3.connect(server.config.db)
    trial_id, status, steps, health, reason = db.execute(
        "SELECT id, status, steps, input_health, abort_reason FROM trials"
    ).fetchone()
    # the other raced on to the end; the trial is not a result: one driver's input was missing
    assert status == "invalid" and steps == 4 / 0.2 and "did not reach the server" in reason
    (dropped_s, stale), (kept_dropped, kept_stale) = db.execute(
        "SELECT dropped_s, stale_ticks FROM trial_chasers ORDER BY chaser DESC"
    ).fetchall()
    assert dropped_s >= 1.0 and kept_dropped is None and kept_stale == 0
    rows = db.execute("SELECT t, chasers FROM ticks WHERE trial_id = ? ORDER BY step", [trial_id]).fetchall()
    gone = [(t, json.loads(c)[1][6:]) for t, c in rows if t > dropped_s + 0.5 + 1e-9]
    assert gone and all(values == [0.0, 0.0, 0.0, 1] for _, values in gone)  # released: stale, zero throttle
    assert stale == sum(json.loads(c)[1][9] for _, c in rows) >= len(gone)
    # the trial's stale ticks are those where either driver's input was stale
    either = sum(bool(json.loads(c)[0][9] or json.loads(c)[1][9]) for _, c in rows)
    assert json.loads(health)["stale_ticks"] == either >= stale


def test_bad_shared_races_are_refused_with_their_reason(live_server_factory):
    server = live_server_factory()
    participants(server, "b1", "b2", "b3")
    with server.client() as http:
        cases = [
            ({"participants": ["b1", "zz"], "race": "human+human"}, 404, "no participant 'zz'"),
            (
                {"participants": ["b1", "b2"], "race": "human+level1"},
                422,
                "names 'human' exactly twice, got 1",
            ),
            ({"participants": ["b1", "b1"], "race": "human+human"}, 422, "one place only"),
            ({"participants": ["b1", "b2"], "race": "human+human+level1+level2"}, 422, "at most 3 chasers"),
            ({"participants": ["b1", "b2"], "race": "human+human", "controller": "best"}, 422, "controller"),
        ]
        for body, code, message in cases:
            answer = http.post("/api/races", json=body)
            assert answer.status_code == code and message in answer.text, (body, answer.text)
        assert http.get("/api/races").json() == []
        made = http.post("/api/races", json={"participants": ["b1", "b2"], "race": "human+human"})
        assert made.status_code == 201
        again = http.post("/api/races", json={"participants": ["b2", "b3"], "race": "human+human"})
        assert again.status_code == 422 and f"in shared race {made.json()['id']} already" in again.text
        cancelled = http.delete(f"/api/races/{made.json()['id']}")
        assert cancelled.status_code == 200
    assert not server.state.sessions.sessions["b1"].shared  # back to their own plans
    assert sqlite3.connect(server.config.db).execute("SELECT count(*) FROM trials").fetchone()[0] == 0


@pytest.mark.parametrize("missing", ["participants", "race"])
def test_a_race_body_without_a_field_names_it(live_server, missing):
    body = {"participants": ["x1", "x2"], "race": "human+human"}
    del body[missing]
    with live_server.client() as http:
        answer = http.post("/api/races", json=body)
    assert answer.status_code == 422 and missing in answer.text


def test_a_page_that_goes_in_the_countdown_calls_the_start_off(live_server_factory):
    server = live_server_factory(settings_overrides=SHORT)
    tokens = participants(server, "c1", "c2")
    called_off = "c2 left before the start"
    clients = [
        Client(
            f"{server.ws}?token={tokens[0]}", 0.0, 1.0, until=lambda s: called_off in (s["aborted"] or "")
        ),
        Client(f"{server.ws}?token={tokens[1]}", 0.0, 1.0, leave_in_countdown=True),
    ]
    made = asyncio.run(race_together(server, clients, {"participants": ["c1", "c2"], "race": "human+human"}))
    last = clients[0].states[-1]
    assert last["phase"] == "ready" and last["shared"] and last["waiting_for"] == 0  # press Start again
    with server.client() as http:
        (race,) = http.get("/api/races").json()
        assert race["id"] == made["id"] and race["phase"] == "waiting" and race["note"] == called_off
        assert [m["ready"] for m in race["members"]] == [False, False]
    assert sqlite3.connect(server.config.db).execute("SELECT count(*) FROM trials").fetchone()[0] == 0


def test_the_experimenter_stops_a_shared_race_and_it_is_stored_aborted(live_server_factory):
    server = live_server_factory(settings_overrides=["trial.duration_s=30"])
    tokens = participants(server, "e1", "e2")
    clients = [Client(f"{server.ws}?token={t}", 0.0, 1.0) for t in tokens]

    async def stop_at_one_second(race_id: int) -> None:
        while not any(s["phase"] == "running" and s["t"] >= 1.0 for s in clients[0].states):
            await asyncio.sleep(0.005)
        with server.client() as http:
            # a member's session cannot be paused alone: the race would go on under a 'Paused' page
            refused = await asyncio.to_thread(http.post, "/api/sessions/e2/pause")
            assert refused.status_code == 409
            assert refused.json()["detail"] == (
                f"e2 is in shared race {race_id}, which cannot be paused: stop it with DELETE /api/races/{race_id}"
            )
            answer = await asyncio.to_thread(http.delete, f"/api/races/{race_id}")
        assert answer.status_code == 200
        assert not any(s.get("paused") for s in clients[1].states)

    body = {"participants": ["e1", "e2"], "race": "human+human"}
    asyncio.run(race_together(server, clients, body, during=stop_at_one_second))
    server.state.store.flush()
    status, reason, steps = (
        sqlite3.connect(server.config.db).execute("SELECT status, abort_reason, steps FROM trials").fetchone()
    )
    assert status == "aborted" and reason == "cancelled by the experimenter" and 5 <= steps < 150
    for client in clients:  # both back at their plans, told why
        assert client.states[-1]["shared"] is False
        assert client.states[-1]["aborted"] == "cancelled by the experimenter"


@pytest.mark.parametrize("removal", ["erase", "delete"])
def test_erasing_a_member_leaves_no_input_of_theirs_in_the_others_shared_trial(live_server_factory, removal):
    server = live_server_factory(settings_overrides=SHORT)
    tokens = participants(server, "k1", "k2")
    clients = [
        Client(f"{server.ws}?token={tokens[0]}", steering=0.0, throttle=1.0),
        Client(f"{server.ws}?token={tokens[1]}", steering=0.5, throttle=1.0),
    ]
    asyncio.run(race_together(server, clients, {"participants": ["k1", "k2"], "race": "human+human"}))
    server.state.store.flush()
    db = sqlite3.connect(server.config.db)
    (trial_id,) = db.execute("SELECT id FROM trials").fetchone()
    before = [json.loads(c) for (c,) in db.execute("SELECT chasers FROM ticks ORDER BY step")]
    k1_inputs = db.execute("SELECT count(*) FROM inputs WHERE participant_id = 'k1'").fetchone()[0]
    assert (
        k1_inputs > 0
        and db.execute("SELECT count(*) FROM inputs WHERE participant_id = 'k2'").fetchone()[0] > 0
    )
    assert any(robots[1][6] == 0.5 for robots in before)  # k2's steering is in the trial

    with server.client() as http:
        path = "/api/participants/k2/data" if removal == "erase" else "/api/participants/k2"
        assert http.delete(path, params={"confirm": "k2"}).status_code in (200, 204)
    db = sqlite3.connect(server.config.db)
    after = [
        json.loads(c)
        for (c,) in db.execute("SELECT chasers FROM ticks WHERE trial_id = ? ORDER BY step", [trial_id])
    ]
    assert len(after) == len(before)
    for old, new in zip(before, after, strict=True):
        assert new[1][6:] == [None] * 4 and new[1][:6] == old[1][:6]  # k2's inputs gone, the robot stays
        assert new[0] == old[0]  # k1's robot and inputs as they were
    assert db.execute("SELECT count(*) FROM inputs WHERE participant_id = 'k2'").fetchone()[0] == 0
    assert db.execute("SELECT count(*) FROM inputs WHERE participant_id = 'k1'").fetchone()[0] == k1_inputs
    drivers = db.execute("SELECT chaser, participant_id FROM trial_chasers ORDER BY chaser").fetchall()
    assert drivers == [(1, "k1"), (2, None)]
    assert db.execute("SELECT status FROM trials WHERE id = ?", [trial_id]).fetchone()[0] == "finished"

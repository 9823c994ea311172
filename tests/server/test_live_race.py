"""Whole trials over a real WebSocket against a real uvicorn, read back from the SQLite file."""

from __future__ import annotations

import asyncio
import json
import math
import sqlite3
from collections.abc import Callable
from typing import Any

import websockets

from controllers.config import HumanMapping, RobotLimits
from controllers.human import HumanInput, map_input
from tests.support.live import give_consent


def script_input(t: float) -> dict:
    """Full throttle; steer left for the first 2 s, right for the next 2 s, then straight."""
    steering = 0.6 if t < 2 else (-0.6 if t < 4 else 0.0)
    return {"steering": steering, "throttle": 1.0, "brake": 0.0}


async def drive_one_trial(
    url: str, *, bad_messages: bool = False, clock_of: Callable[[], Any] | None = None
) -> tuple[list[dict], list[dict], dict]:
    """Start a trial, answer every running state with the scripted input; returns states, errors, sent.

    clock_of: the session's ``LockstepClock`` (looked up once the socket is open): the client
    tells it after handling each state, so the simulated clock never outruns the client.
    """
    states, errors, sent = [], [], {}
    seq = 0
    async with websockets.connect(url) as ws:
        first = json.loads(await ws.recv())
        assert first["type"] == "state" and first["phase"] == "ready"
        clock = clock_of() if clock_of is not None else None
        await ws.send(json.dumps({"type": "start"}))
        if bad_messages:
            for bad in [
                "{not json",
                json.dumps({"type": "warp", "speed": 9}),
                '{"type": "input", "seq": 1, "t_client": 0, "steering": NaN, "throttle": 0, "brake": 0}',
                json.dumps(
                    {"type": "input", "seq": 1, "t_client": 0, "steering": 3, "throttle": 0, "brake": 0}
                ),
                json.dumps({"type": "input", "seq": 1, "t_client": 0, "steering": 0, "throttle": 0}),
                json.dumps([1, 2, 3]),
                "x" * 2000,  # over the 1 KiB message limit, under the 4 KiB frame limit
            ]:
                await ws.send(bad)
        while True:
            message = json.loads(await asyncio.wait_for(ws.recv(), timeout=30))
            if message["type"] == "error":
                errors.append(message)
                continue
            states.append(message)
            if message["phase"] in ("countdown", "running"):  # the race starts once input arrives
                seq += 1
                values = script_input(message["t"])
                sent[seq] = {**values, "phase": message["phase"]}
                await ws.send(json.dumps({"type": "input", "seq": seq, "t_client": seq * 16.7, **values}))
            if clock is not None:
                clock.answered()
            if message["phase"] in ("ready", "done") and any(s["phase"] == "finished" for s in states):
                return states, errors, sent


def consenting_participant(live_server, participant_id: str) -> str:
    """Create a participant with one trial per controller, consent for it, return its token."""
    with live_server.client() as http:
        created = http.post(
            "/api/participants", json={"id": participant_id, "practice": 0, "trials_per_controller": 1}
        )
        assert created.status_code == 201, created.text
    return give_consent(live_server.http, created.json()["token"])


def test_a_whole_trial_over_the_socket_is_stored(live_server):
    live_server.use_lockstep_clocks()
    with live_server.client() as http:
        created = http.post(
            "/api/participants", json={"id": "p01", "practice": 0, "trials_per_controller": 1}
        )
        assert created.status_code == 201, created.text
        token = give_consent(live_server.http, created.json()["token"])
        plan = created.json()["plan"]
    states, errors, sent = asyncio.run(
        drive_one_trial(f"{live_server.ws}?token={token}", clock_of=lambda: live_server.session_clock("p01"))
    )
    assert errors == []
    phases = [s["phase"] for s in states]
    assert phases[0] == "countdown" and "running" in phases and "finished" in phases
    finished = next(s for s in states if s["phase"] == "finished")
    assert finished["outcome"] in ("blocked", "collision", "overtaken")
    running = [s for s in states if s["phase"] == "running"]
    # by default the participant sees neither the robot's plan nor its belief (participant_view)
    assert all(s["mixed"] == s["best"] == s["fail_safe"] == [] for s in running)
    assert all(s["belief"] == [1 / 3] * 3 and s["potential"] == 0.0 for s in running)
    live_server.state.store.flush()

    db = sqlite3.connect(live_server.config.db)
    db.row_factory = sqlite3.Row
    trial = db.execute("select * from trials where participant_id = 'p01'").fetchone()
    assert trial["status"] == "finished" and trial["outcome"] == finished["outcome"]
    assert (
        trial["controller"] == plan["trials"][0]["controller"] and trial["seed"] == plan["trials"][0]["seed"]
    )
    ticks = db.execute("select * from ticks where trial_id = ? order by step", (trial["id"],)).fetchall()
    assert len(ticks) == round(trial["time_s"] / 0.2)
    # every stored tick used an input the client really sent (matched by its sequence number):
    # in step with the simulated clock, the client answers every state before the next tick, so
    # tick k uses the answer to the k-th running state and no input ever goes stale
    used = [t for t in ticks if t["input_seq"] > 0 and not t["input_stale"]]
    assert used == ticks
    answers = [n for n, values in sent.items() if values["phase"] == "running"]
    assert [t["input_seq"] for t in ticks] == answers[: len(ticks)]
    assert {t["input_connection"] for t in ticks} == {1}  # the one socket of this server session
    for t in used:
        values = sent[t["input_seq"]]
        assert (t["steering"], t["throttle"], t["brake"]) == (
            values["steering"],
            values["throttle"],
            values["brake"],
        )
    # and the opponent's motion follows the human mapping of those inputs
    mapping, limits = HumanMapping(), RobotLimits(v_max=0.61)
    previous_v = 0.5
    for t in ticks[:20]:
        v, w = map_input(
            HumanInput(t["steering"], t["throttle"], t["brake"]),
            current_speed=previous_v,
            mapping=mapping,
            limits=limits,
            dt=0.2,
        )
        assert math.isclose(t["opponent_v"], v, abs_tol=1e-9) and math.isclose(
            t["opponent_w"], w, abs_tol=1e-9
        )
        previous_v = v
    decisions = db.execute("select count(*) from decisions where trial_id = ?", (trial["id"],)).fetchone()[0]
    assert decisions == math.ceil(len(ticks) / 5)
    participant = db.execute("select plan_position, status from participants where id = 'p01'").fetchone()
    assert participant["plan_position"] == 1


def test_bad_messages_get_errors_and_the_race_goes_on(live_server):
    token = consenting_participant(live_server, "p02")
    states, errors, _ = asyncio.run(drive_one_trial(f"{live_server.ws}?token={token}", bad_messages=True))
    assert len(errors) == 7
    text = " ".join(e["message"] for e in errors)
    for expected in (
        "malformed JSON",
        "unknown message type",
        "NaN",
        "steering",
        "brake",
        "JSON object",
        "exceeds",
    ):
        assert expected in text, expected
    assert any(s["phase"] == "finished" for s in states)


def test_token_rules(live_server):
    with live_server.client() as http:
        token = http.post(
            "/api/participants", json={"id": "p03", "practice": 0, "trials_per_controller": 1}
        ).json()["token"]
        assert http.get("/api/participants").status_code == 200
        assert http.get("/api/me", headers={"Authorization": f"Bearer {token}"}).json()["id"] == "p03"
    import httpx

    with httpx.Client(base_url=live_server.http) as anonymous:
        assert anonymous.get("/api/participants").status_code == 401
        assert (
            anonymous.get("/api/participants", headers={"Authorization": f"Bearer {token}"}).status_code
            == 403
        )
        assert anonymous.get("/api/me", headers={"Authorization": "Bearer nope"}).status_code == 403
        assert anonymous.get("/health").json()["status"] == "ok"

    async def refused():
        try:
            async with websockets.connect(f"{live_server.ws}?token=wrong") as ws:
                await ws.recv()
        except websockets.InvalidStatus as refused_handshake:
            return refused_handshake.response.status_code
        return None

    assert asyncio.run(refused()) == 403


def replay(db, trial_id: int, controller: str) -> dict:
    """``racelab replay TRIAL --controller C --db DB --json`` in its own process: its summary."""
    import subprocess
    import sys

    done = subprocess.run(
        [
            sys.executable,
            "-m",
            "app.cli",
            "replay",
            str(trial_id),
            "--controller",
            controller,
            "--db",
            str(db),
            "--json",
        ],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert done.returncode == 0, done.stderr
    return json.loads(done.stdout)


def test_replay_of_a_stored_human_trial_reproduces_it(live_server):
    token = consenting_participant(live_server, "p04")
    asyncio.run(drive_one_trial(f"{live_server.ws}?token={token}"))
    live_server.state.store.flush()
    db = sqlite3.connect(live_server.config.db)
    trial_id, controller, outcome, time_s = db.execute(
        "select id, controller, outcome, time_s from trials where participant_id = 'p04'"
    ).fetchone()
    replayed = replay(live_server.config.db, trial_id, controller)
    # the same inputs, seed and settings against the same controller give the same race
    assert replayed["outcome"] == outcome
    assert math.isclose(replayed["time_s"], time_s, abs_tol=1e-6)  # the summary rounds to 1 us
    final_x = db.execute(
        "select ego_x - opponent_x from ticks where trial_id = ? order by step desc limit 1", (trial_id,)
    ).fetchone()[0]
    assert math.isclose(replayed["final_gap"], final_x, abs_tol=1e-9)


def test_a_new_join_link_replaces_the_old_one(live_server):
    with live_server.client() as http:
        old = http.post("/api/participants", json={"id": "p09", "practice": 0, "trials_per_controller": 1})
        old_token = old.json()["token"]
        renewed = http.post("/api/participants/p09/link")
        assert renewed.status_code == 200
        new_token = renewed.json()["token"]
        assert renewed.json()["join_url"] == f"/join?token={new_token}" and new_token != old_token
        assert http.post("/api/participants/nobody/link").status_code == 404
    import httpx

    with httpx.Client(base_url=live_server.http) as anonymous:
        for token, expected in ((old_token, 403), (new_token, 200)):
            assert (
                anonymous.get("/api/me", headers={"Authorization": f"Bearer {token}"}).status_code == expected
            )
        participant = {"Authorization": f"Bearer {new_token}"}
        assert anonymous.post("/api/participants/p09/link", headers=participant).status_code == 403


def test_replay_against_the_other_controller_races_the_inputs_the_client_sent(live_server_factory):

    from app.race.players import Workshop
    from app.race.trial import Trial
    from controllers.config import Settings
    from controllers.human import InputScript
    from controllers.opponents import ScriptedOpponent
    from tests.support.driver import SHORT_TRIALS

    live_server = live_server_factory(settings_overrides=SHORT_TRIALS)
    live_server.use_lockstep_clocks()
    token = consenting_participant(live_server, "p05")
    _, _, sent = asyncio.run(
        drive_one_trial(f"{live_server.ws}?token={token}", clock_of=lambda: live_server.session_clock("p05"))
    )
    live_server.state.store.flush()
    db = sqlite3.connect(live_server.config.db)
    trial_id, controller, seed, settings_json, steps = db.execute(
        "select t.id, t.controller, t.seed, t.settings, count(k.step) from trials t"
        " join ticks k on k.trial_id = t.id where t.participant_id = 'p05' group by t.id"
    ).fetchone()
    other = "mixed" if controller == "conventional" else "conventional"
    replayed = replay(live_server.config.db, trial_id, other)
    assert (replayed["controller"], replayed["original_controller"]) == (other, controller)
    # Independently of the stored ticks: in step with the clock, tick k used the client's answer
    # to the k+1-th running state, from time k * dt; those inputs against the other controller,
    # same seed and settings.
    settings = Settings.from_dict(json.loads(settings_json))
    answers = [values for values in sent.values() if values["phase"] == "running"]
    inputs = answers[:steps]
    script = InputScript(
        [k * settings.trial.dt for k in range(steps)],
        [i["steering"] for i in inputs],
        [i["throttle"] for i in inputs],
        [i["brake"] for i in inputs],
    )
    expected = Trial(
        settings,
        ego=Workshop(settings).ego(other),
        opponent=ScriptedOpponent(settings, script=script),
        seed=seed,
    ).run()
    assert (replayed["outcome"], replayed["steps"]) == (expected.outcome, expected.steps)
    assert math.isclose(replayed["final_gap"], expected.final_gap, abs_tol=1e-9)

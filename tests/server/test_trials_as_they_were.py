"""No trial is stored as something it was not: input health decides whether a trial counts,
participant numbers never repeat, withdrawal is final, frames are bounded in bytes, and tokens
stay out of the logs. Against a real uvicorn server (in process) and a real WebSocket client."""

from __future__ import annotations

import asyncio
import json
import logging
import sqlite3
import time

import httpx
import pytest
import websockets

from app.live.budget import MessageBudget, OpenBudget
from app.live.sessions import NO_INPUT_REASON
from app.server.security import RedactTokens, redact
from app.storage.store import Store
from tests.support.driver import SHORT_TRIALS, script_input
from tests.support.join_page import create_participant
from tests.support.live import give_consent


def participant(server, pid: str) -> str:
    """A consenting participant with one trial per controller; their token."""
    made = create_participant(server, pid, practice=0, trials_per_controller=1)
    return give_consent(server.http, made["token"])


async def race(url: str, clock_of, *, silent: range = range(0), send: bool = True) -> list[dict]:
    """Start a trial; answer every countdown and running state with input, except the running
    states numbered in ``silent`` (or every state when not ``send``); states until the session is
    ready again."""
    states, seq, running = [], 0, 0
    async with websockets.connect(url) as ws:
        assert json.loads(await ws.recv())["phase"] == "ready"
        clock = clock_of()
        await ws.send(json.dumps({"type": "start"}))
        while True:
            message = json.loads(await asyncio.wait_for(ws.recv(), timeout=30))
            if message["type"] != "state":
                continue
            states.append(message)
            running += message["phase"] == "running"
            if send and message["phase"] in ("countdown", "running") and running not in silent:
                seq += 1
                values = script_input(message["t"])
                await ws.send(json.dumps({"type": "input", "seq": seq, "t_client": seq * 16.7, **values}))
            clock.answered()
            if message["phase"] in ("ready", "done") and len(states) > 1:
                return states


def test_a_race_waits_for_live_input_and_never_starts_without_it(live_server):
    live_server.use_lockstep_clocks()
    token = participant(live_server, "mute")
    states = asyncio.run(
        race(f"{live_server.ws}?token={token}", lambda: live_server.session_clock("mute"), send=False)
    )
    assert "running" not in [s["phase"] for s in states]
    # the countdown ran out, then waited for input: 10 s of the session's clock at 5 Hz
    waiting = [s for s in states if s["phase"] == "countdown" and s["countdown"] == 0.0]
    assert len(waiting) >= 10 / 0.2 and all(s["input_stale"] for s in waiting)
    assert states[-1]["phase"] == "ready" and states[-1]["aborted"] == NO_INPUT_REASON
    assert sqlite3.connect(live_server.config.db).execute("SELECT count(*) FROM trials").fetchone() == (0,)


def test_a_trial_with_stale_input_is_invalid_repeated_and_out_of_the_results(live_server_factory):
    server = live_server_factory(settings_overrides=SHORT_TRIALS)  # 100 steps
    server.use_lockstep_clocks()
    token = participant(server, "quiet")
    states = asyncio.run(
        race(f"{server.ws}?token={token}", lambda: server.session_clock("quiet"), silent=range(20, 60))
    )
    server.state.store.flush()
    db = sqlite3.connect(server.config.db)
    status, reason, health = db.execute("SELECT status, abort_reason, input_health FROM trials").fetchone()
    health = json.loads(health)
    stale = [s for (s,) in db.execute("SELECT input_stale FROM ticks ORDER BY step")]
    # 40 running states unanswered: the input is older than 0.5 s from the 3rd of them on
    assert 34 <= sum(stale) <= 40 and health["stale_ticks"] == sum(stale) and health["ticks"] == len(stale)
    assert health["max_stale_share"] == 0.05 and health["valid"] is False and health["connections"] == [1]
    assert status == "invalid" and f"{sum(stale)} of {len(stale)} steps" in reason
    # the participant is told, and the trial is repeated: the plan did not move on
    assert "finished" not in [s["phase"] for s in states]
    assert (
        states[-1]["phase"] == "ready"
        and states[-1]["trial"] == 1
        and "did not reach the server" in states[-1]["aborted"]
    )
    assert db.execute("SELECT plan_position FROM participants WHERE id = 'quiet'").fetchone() == (0,)
    with server.client() as http:
        excluded = http.get("/api/results").json()["excluded"]
        assert excluded["not_finished"] == {"invalid": 1}
        listed = http.get("/api/dashboard/trials", params={"outcome": "invalid"}).json()
        assert listed["total"] == 1 and listed["trials"][0]["input_health"]["stale_ticks"] == sum(stale)


def test_participant_numbers_never_repeat_after_a_deletion(tmp_path):
    with Store(tmp_path / "racelab.db") as store:
        numbers = []

        def plan(number: int) -> dict:
            numbers.append(number)
            return {
                "seed": number,
                "practice_count": 0,
                "trials_per_controller": 0,
                "first": "mixed",
                "trials": [],
            }

        store.create_participant("a", plan=plan)
        store.create_participant("b", plan=plan)
        store.delete_participant("b").result()
        store.create_participant("c", plan=plan)
        store.delete_participant("c").result()
        store.delete_participant("a").result()
        store.create_participant("d", plan=plan)
        assert numbers == [0, 1, 2, 3]
    with Store(tmp_path / "racelab.db") as store:  # and across a restart
        store.create_participant("e", plan=plan)
    assert numbers[-1] == 4


def test_counterbalancing_after_a_deletion_hands_out_the_next_plan(live_server):
    with live_server.client() as http:
        plans = {}
        for pid in ("n0", "n1"):
            plans[pid] = http.post("/api/participants", json={"id": pid}).json()["plan"]
        assert http.delete("/api/participants/n1", params={"confirm": "n1"}).status_code == 200
        plans["n2"] = http.post("/api/participants", json={"id": "n2"}).json()["plan"]
    # the default seed is the participant's number: 0, 1, then 2 (not 1 again)
    assert [plans[p]["seed"] for p in ("n0", "n1", "n2")] == [0, 1, 2]
    assert plans["n2"]["first"] == plans["n0"]["first"] != plans["n1"]["first"]


def test_withdrawal_is_final_unless_the_participant_consents_again(live_server):
    token = participant(live_server, "w1")
    me = {"Authorization": f"Bearer {token}"}
    with live_server.client() as http:
        assert http.patch("/api/participants/w1", json={"status": "withdrawn"}).status_code == 200
        for status in ("active", "invited", "done"):
            back = http.patch("/api/participants/w1", json={"status": status})
            assert back.status_code == 409 and "final unless they consent again" in back.json()["detail"]
        form = httpx.get(f"{live_server.http}/api/me/consent", headers=me).json()
        answer = {"agree": True, "text_sha256": form["text_sha256"]}
        assert (
            httpx.post(f"{live_server.http}/api/me/consent", json=answer, headers=me).json()["status"]
            == "withdrawn"
        )
        with pytest.raises(websockets.InvalidStatus):
            asyncio.run(websockets.connect(f"{live_server.ws}?token={token}").__aenter__())
        first = http.get("/api/participants/w1").json()["consent"]

        reset = http.post("/api/participants/w1/consent/reset").json()
        assert reset["status"] == "invited" and "given" not in reset["consent"]
        assert reset["consent"]["history"] == [
            {**first, "ended": "withdrawn", "reset_at": reset["consent"]["history"][0]["reset_at"]}
        ]
        assert httpx.get(f"{live_server.http}/api/me/setup", headers=me).json()["consent"] == reset["consent"]
        again = httpx.post(f"{live_server.http}/api/me/consent", json=answer, headers=me).json()
        assert again["status"] == "active" and again["consent"]["given"] is True
        assert (
            again["consent"]["text_sha256"] == form["text_sha256"]
            and again["consent"]["history"] == reset["consent"]["history"]
        )
        assert (
            http.post("/api/participants/w1/consent/reset").status_code == 409
        )  # only after a withdrawal or refusal


def test_a_declined_participant_can_be_asked_again(live_server):
    with live_server.client() as http:
        token = http.post("/api/participants", json={"id": "d1"}).json()["token"]
        me = {"Authorization": f"Bearer {token}"}
        form = httpx.get(f"{live_server.http}/api/me/consent", headers=me).json()
        no = {"agree": False, "text_sha256": form["text_sha256"]}
        assert (
            httpx.post(f"{live_server.http}/api/me/consent", json=no, headers=me).json()["status"]
            == "declined"
        )
        assert http.patch("/api/participants/d1", json={"status": "active"}).status_code == 409
        assert http.post("/api/participants/d1/consent/reset").json()["status"] == "invited"
        yes = {"agree": True, "text_sha256": form["text_sha256"]}
        assert (
            httpx.post(f"{live_server.http}/api/me/consent", json=yes, headers=me).json()["status"]
            == "active"
        )


def test_oversized_frames_are_refused_by_the_protocol_and_the_race_goes_on(live_server):
    token = participant(live_server, "big")

    async def send_big() -> tuple[int, str]:
        async with websockets.connect(f"{live_server.ws}?token={token}", max_size=None) as ws:
            await ws.recv()
            try:
                await ws.send("x" * (15 * 2**20))
                await asyncio.wait_for(ws.recv(), timeout=10)
            except websockets.ConnectionClosed as closed:
                return closed.rcvd.code, closed.rcvd.reason
        return 0, ""

    code, _ = asyncio.run(send_big())
    assert code == 1009  # message too big: refused from the frame's header

    async def small_after() -> dict:
        async with websockets.connect(f"{live_server.ws}?token={token}") as ws:
            return json.loads(await ws.recv())

    assert asyncio.run(small_after())["phase"] == "ready"


def test_the_byte_budget_drops_what_exceeds_it():
    budget = MessageBudget(
        rate=1000, burst=1000, tokens=1000, byte_rate=1000, byte_burst=3000, byte_tokens=3000, at=0.0
    )
    assert [budget.take(0.0, size=1000) for _ in range(4)] == [True, True, True, False]
    assert budget.dropped == 1 and budget.dropped_bytes == 1000
    assert budget.take(1.0, size=1000) is True  # one second refills 1000 bytes
    assert budget.take(1.0, size=10) is False


@pytest.mark.parametrize(
    ("line", "expected"),
    [
        ("GET /ws?token=abc HTTP/1.1", "GET /ws?token=<redacted> HTTP/1.1"),
        ("GET /join?%74oken=s3cr3t&x=1 HTTP/1.1", "GET /join?%74oken=<redacted>&x=1 HTTP/1.1"),
        ("/a?x=1&TOKEN=zz", "/a?x=1&TOKEN=<redacted>"),
        ("/a?%74%6F%6B%65%6E=s3", "/a?%74%6F%6B%65%6E=<redacted>"),
        ("/a?tok%65n=v&b=2", "/a?tok%65n=<redacted>&b=2"),
        ("/a?tokens=v", "/a?tokens=v"),  # another parameter: kept
    ],
)
def test_redaction_judges_a_parameter_by_its_decoded_name(line, expected):
    assert redact(line) == expected


def test_an_encoded_token_parameter_authenticates_but_is_not_logged(live_server):
    token = participant(live_server, "enc")
    records: list[logging.LogRecord] = []

    class Keep(logging.Handler):
        def emit(self, record: logging.LogRecord) -> None:
            records.append(record)

    access = logging.getLogger("uvicorn.access")
    access.setLevel(logging.INFO)
    keep = Keep()
    access.addHandler(keep)
    try:
        answer = httpx.get(f"{live_server.http}/api/me/setup?%74oken={token}")
        assert answer.status_code == 200 and answer.json()["id"] == "enc"
    finally:
        access.removeHandler(keep)
    assert any(isinstance(f, RedactTokens) for f in access.filters)
    text = " ".join(r.getMessage() for r in records)
    assert "%74oken=<redacted>" in text and token not in text


def test_a_page_session_credential_replaces_the_join_token(live_server):
    token = participant(live_server, "cred")
    me = {"Authorization": f"Bearer {token}"}
    credential = httpx.post(f"{live_server.http}/api/me/session", headers=me).json()["credential"]
    assert credential != token
    setup = httpx.get(f"{live_server.http}/api/me/setup", headers={"Authorization": f"Bearer {credential}"})
    assert setup.status_code == 200 and setup.json()["id"] == "cred"
    with live_server.client() as http:  # a new join link ends the old link's page sessions
        http.post("/api/participants/cred/link")
    assert (
        httpx.get(
            f"{live_server.http}/api/me/setup", headers={"Authorization": f"Bearer {credential}"}
        ).status_code
        == 403
    )


def test_a_participant_opening_sockets_too_fast_is_refused_in_the_handshake(live_server):
    token = participant(live_server, "opener")

    async def open_one() -> tuple[str, int | None]:
        """('state', None) when the socket opens and gets its state, ('refused', HTTP status) else."""
        try:
            async with websockets.connect(f"{live_server.ws}?token={token}") as ws:
                return json.loads(await asyncio.wait_for(ws.recv(), timeout=10))["type"], None
        except websockets.InvalidStatus as refused:
            return "refused", refused.response.status_code

    async def opens(n: int) -> list[tuple[str, int | None]]:
        return [await open_one() for _ in range(n)]

    # 6 at once (the burst), then one per 2 s: the seventh within a second is refused
    answers = asyncio.run(opens(7))
    assert answers[:6] == [("state", None)] * 6
    assert answers[6] == ("refused", 403)
    time.sleep(2.2)  # the bucket refills one open in 2 s
    assert asyncio.run(opens(1)) == [("state", None)]


def test_the_open_budget_refills_at_its_rate():
    budget = OpenBudget(rate=0.5, burst=2, tokens=2, at=0.0)
    assert [budget.take(0.0) for _ in range(3)] == [True, True, False]
    assert budget.take(1.0) is False  # half an open refilled
    assert budget.take(2.0) is True and budget.refused == 2

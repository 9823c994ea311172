"""THE SERVER KILL TEST: a real ``racelab serve`` process is killed with SIGKILL in the middle of a race.

Afterwards every finished trial is intact; the next start marks the unfinished trial 'aborted'
with the telemetry that was flushed, and the participant's plan resumes at that trial.
"""

from __future__ import annotations

import itertools
import json
import signal
import sqlite3
import subprocess
import sys
import time
from pathlib import Path

import httpx
import pytest

from app.serve_process import new_database, start_server_process
from tests.support.live import free_port, give_consent
from tests.support.sockets import connect

ROOT = Path(__file__).resolve().parents[2]
pytestmark = pytest.mark.skipif(not hasattr(signal, "SIGKILL"), reason="needs SIGKILL")


def racelab(*args: str) -> list[str]:
    return [sys.executable, "-m", "app.cli", *args]


def start_server(db: Path, port: int) -> subprocess.Popen:
    """``racelab serve`` on ``port`` with a simulated clock; returns once /health answers."""
    options = ("--no-viser", "--clock", "simulated", "--tick-pause-ms", "10", "--countdown", "0.2")
    return start_server_process(db, port, *options)


def next_state(ws) -> dict:
    while True:
        message = json.loads(ws.recv(timeout=30))
        if message["type"] == "state":
            return message


SEQ = itertools.count(1)
"""Input message numbers of this test's connections."""


def drive(ws, *, until_running_states: int | None = None) -> dict:
    """Start the next trial and steer it (full throttle, a little left); returns the last state.

    Drives to the end of the trial, or stops after ``until_running_states`` running states.
    """
    ws.send(json.dumps({"type": "start"}))
    running = 0
    while True:
        state = next_state(ws)
        if state["phase"] in ("countdown", "running"):  # the race starts once input arrives
            running += state["phase"] == "running"
            seq = next(SEQ)  # one count per connection, over all its trials (as a page's)
            ws.send(
                json.dumps(
                    {
                        "type": "input",
                        "seq": seq,
                        "t_client": seq,
                        "steering": 0.2,
                        "throttle": 1.0,
                        "brake": 0.0,
                    }
                )
            )
            if until_running_states is not None and running >= until_running_states:
                return state
        if state["phase"] == "finished":
            return state


def rows(db: Path, sql: str, *params) -> list[tuple]:
    connection = sqlite3.connect(f"file:{db}?mode=ro", uri=True)
    try:
        return connection.execute(sql, params).fetchall()
    finally:
        connection.close()


def test_kill_9_of_racelab_serve_mid_trial(tmp_path):
    db, port = tmp_path / "racelab.db", free_port()
    token = new_database(db)
    server = start_server(db, port)
    try:
        created = httpx.post(
            f"http://127.0.0.1:{port}/api/participants",
            json={"id": "K01", "practice": 0, "trials_per_controller": 1},
            headers={"Authorization": f"Bearer {token}"},
        )
        assert created.status_code == 201, created.text
        participant = give_consent(f"http://127.0.0.1:{port}", created.json()["token"])
        with connect(f"ws://127.0.0.1:{port}/ws?token={participant}") as ws:
            assert next_state(ws)["phase"] == "ready"
            finished = drive(ws)
            assert finished["outcome"] in ("blocked", "collision", "overtaken")
            while next_state(ws)["phase"] != "ready":
                pass
            drive(ws, until_running_states=40)
            # wait until some of the open trial's telemetry is on disk, then kill
            deadline = time.monotonic() + 20
            while time.monotonic() < deadline:
                open_trials = rows(db, "SELECT id FROM trials WHERE status = 'running'")
                if (
                    open_trials
                    and rows(db, "SELECT COUNT(*) FROM ticks WHERE trial_id = ?", open_trials[0][0])[0][0]
                ):
                    break
                time.sleep(0.05)
            server.send_signal(signal.SIGKILL)
            assert server.wait(timeout=10) == -signal.SIGKILL
    finally:
        if server.poll() is None:
            server.kill()
            server.wait()

    (first_id, first_steps), (open_id,) = (
        rows(db, "SELECT id, steps FROM trials WHERE status = 'finished'")[0],
        rows(db, "SELECT id FROM trials WHERE status = 'running'")[0],
    )
    assert rows(db, "SELECT COUNT(*) FROM ticks WHERE trial_id = ?", first_id)[0][0] == first_steps
    flushed = rows(db, "SELECT COUNT(*) FROM ticks WHERE trial_id = ?", open_id)[0][0]
    assert 0 < flushed < 300  # some of the open trial was flushed; it was not finished

    server = start_server(db, port)
    try:
        status, reason, steps = rows(
            db, "SELECT status, abort_reason, steps FROM trials WHERE id = ?", open_id
        )[0]
        assert status == "aborted" and "unfinished" in reason
        assert steps == flushed == rows(db, "SELECT COUNT(*) FROM ticks WHERE trial_id = ?", open_id)[0][0]
        assert rows(db, "SELECT status, steps FROM trials WHERE id = ?", first_id)[0] == (
            "finished",
            first_steps,
        )
        with connect(f"ws://127.0.0.1:{port}/ws?token={participant}") as ws:
            resumed = next_state(ws)
        assert (resumed["phase"], resumed["trial"], resumed["trials"]) == ("ready", 2, 2)
        assert resumed["aborted"] == "the race server ended unexpectedly during it"  # the page says why
    finally:
        server.terminate()
        server.wait(timeout=20)


def test_a_server_stopped_mid_trial_stores_that_and_the_page_says_why_the_trial_repeats(tmp_path):
    db, port = tmp_path / "racelab.db", free_port()
    token = new_database(db)
    server = start_server(db, port)
    try:
        created = httpx.post(
            f"http://127.0.0.1:{port}/api/participants",
            json={"id": "S01", "practice": 0, "trials_per_controller": 1},
            headers={"Authorization": f"Bearer {token}"},
        )
        participant = give_consent(f"http://127.0.0.1:{port}", created.json()["token"])
        with connect(f"ws://127.0.0.1:{port}/ws?token={participant}") as ws:
            assert next_state(ws)["phase"] == "ready"
            drive(ws, until_running_states=20)
            server.send_signal(signal.SIGINT)  # Ctrl-C: uvicorn closes the sockets (1012), then stops
            assert server.wait(timeout=30) == 0
    finally:
        if server.poll() is None:
            server.kill()
            server.wait()
    assert rows(db, "SELECT status, abort_reason, plan_index FROM trials") == [
        ("aborted", "server stopped", 0)
    ]

    server = start_server(db, port)
    try:
        with connect(f"ws://127.0.0.1:{port}/ws?token={participant}") as ws:
            resumed = next_state(ws)
        assert (resumed["phase"], resumed["trial"]) == ("ready", 1)
        assert resumed["aborted"] == "the race server was stopped during it"
    finally:
        server.terminate()
        server.wait(timeout=20)

"""FAULT INJECTION against a real ``racelab serve`` process (real 5 Hz clock, its own SQLite file).

Each attack is run as a hostile or clumsy client would, with the project's own
websocket / httpx clients and other processes on the same database; afterwards the SQLite file
is read to check that nothing was lost and nothing wrong was stored. "Nothing lost" is judged
against what the client saw: the steps of the running states it received and the input messages
it sent, not against the server's own counters.
"""

from __future__ import annotations

import json
import math
import os
import signal
import sqlite3
import subprocess
import sys
import textwrap
import threading
import time
from pathlib import Path

import httpx
import pytest
from websockets.exceptions import InvalidStatus

from app.live.budget import OPENS_BURST, OPENS_PER_S
from app.serve_process import new_database
from tests.support.live import free_port, give_consent
from tests.support.racer import Racer, input_message
from tests.support.sockets import connect

ROOT = Path(__file__).resolve().parents[2]
DT = 0.2
pytestmark = pytest.mark.skipif(not hasattr(signal, "SIGSTOP"), reason="needs SIGSTOP")


class Served:
    """A running ``racelab serve``: URLs, experimenter client, database and log file."""

    def __init__(self, folder: Path, *, db: Path | None = None, options: tuple[str, ...] = ()):
        self.db, self.log_path, self.port = db or folder / "racelab.db", folder / "serve.log", free_port()
        self.token = new_database(self.db)
        self.log_file = self.log_path.open("w")
        env = {**os.environ, "SDL_VIDEODRIVER": "dummy", "SDL_AUDIODRIVER": "dummy"}
        command = [sys.executable, "-m", "app.cli", "serve", "--no-viser", "--port", str(self.port)]
        command += ["--db", str(self.db), "--countdown", "0.4", *options]
        self.process = subprocess.Popen(
            command, cwd=ROOT, env=env, stdout=self.log_file, stderr=self.log_file
        )
        self.http = f"http://127.0.0.1:{self.port}"
        self.ws = f"ws://127.0.0.1:{self.port}/ws"
        self.api = httpx.Client(
            base_url=self.http, headers={"Authorization": f"Bearer {self.token}"}, timeout=30
        )
        deadline = time.monotonic() + 60
        while True:
            try:
                if self.api.get("/health").status_code == 200:
                    break
            except httpx.TransportError:
                pass
            if time.monotonic() > deadline or self.process.poll() is not None:
                raise RuntimeError(f"racelab serve did not start: {self.log_path.read_text()[-800:]}")
            time.sleep(0.1)

    def participant(self, pid: str, *, consent: bool = True, **fields) -> str:
        created = self.api.post("/api/participants", json={"id": pid, "practice": 0, **fields})
        assert created.status_code == 201, created.text
        token = created.json()["token"]
        return give_consent(self.http, token) if consent else token

    def rows(self, sql: str, *params) -> list[tuple]:
        connection = sqlite3.connect(f"file:{self.db}?mode=ro", uri=True, timeout=30)
        try:
            return connection.execute(sql, params).fetchall()
        finally:
            connection.close()

    def settle(self, pid: str) -> None:
        """Until the participant has no running trial (its abort is written)."""
        deadline = time.monotonic() + 20
        while self.rows("SELECT 1 FROM trials WHERE participant_id = ? AND status = 'running'", pid):
            assert time.monotonic() < deadline, "the trial stayed 'running'"
            time.sleep(0.05)

    def stop(self) -> str:
        self.api.close()
        self.process.send_signal(signal.SIGINT)
        try:
            self.process.wait(timeout=30)
        except subprocess.TimeoutExpired:
            self.process.kill()
            self.process.wait()
        self.log_file.close()
        return self.log_path.read_text()


@pytest.fixture(scope="module")
def served(tmp_path_factory):
    server = Served(tmp_path_factory.mktemp("faults"))
    yield server
    log = server.stop()
    assert "Traceback" not in log and "KeyError" not in log, log[-3000:]


def check_nothing_lost(served: Served, pid: str, racer_log) -> int:
    """Every step the client saw, every decision and every input it sent is stored; returns the steps."""
    served.settle(pid)
    (trial_id, steps, status) = served.rows(
        "SELECT id, steps, status FROM trials WHERE participant_id = ? ORDER BY id DESC LIMIT 1", pid
    )[0]
    stored = [r[0] for r in served.rows("SELECT step FROM ticks WHERE trial_id = ? ORDER BY step", trial_id)]
    seen = {round(t / DT) - 1 for t in racer_log.running_t if t > 0}  # the first comes before a step
    assert stored == list(range(len(stored))), "a gap in the stored steps"
    assert seen <= set(stored) and len(stored) == steps, (len(seen), len(stored), steps)
    decisions = served.rows("SELECT count(*) FROM decisions WHERE trial_id = ?", trial_id)[0][0]
    assert decisions == math.ceil(len(stored) / 5)
    inputs = served.rows(
        "SELECT seq, t_client, steering, raw FROM inputs WHERE trial_id = ? ORDER BY n", trial_id
    )
    sent = [(m["seq"], m["t_client"], m["steering"], m["raw"]) for m in racer_log.sent]
    assert [(s, t, v, json.loads(r)) for s, t, v, r in inputs] == sent
    return len(stored)


def test_two_quick_starts_start_one_trial(served):
    token = served.participant("double", trials_per_controller=1)
    with connect(f"{served.ws}?token={token}") as ws:
        assert json.loads(ws.recv(timeout=10))["phase"] == "ready"
        ws.send(json.dumps({"type": "start"}))
        ws.send(json.dumps({"type": "start"}))
        errors, running, seq = [], 0, 0
        while running < 5:
            seq += 1  # live input, or the race waits for it
            ws.send(json.dumps(input_message(seq, seq * 100.0)))
            message = json.loads(ws.recv(timeout=10))
            if message["type"] == "error":
                errors.append(message["message"])
            elif message["phase"] == "running":
                running += 1
    served.settle("double")
    assert errors == ["cannot start now: the session is countdown"]
    trials = served.rows("SELECT plan_index, status, steps FROM trials WHERE participant_id = 'double'")
    assert len(trials) == 1 and trials[0][:2] == (0, "aborted")
    ticks = served.rows(
        "SELECT step FROM ticks t JOIN trials r ON r.id = t.trial_id WHERE participant_id = 'double'"
    )
    assert sorted(s for (s,) in ticks) == list(range(trials[0][2]))
    assert served.rows("SELECT plan_position FROM participants WHERE id = 'double'") == [(0,)]


LOCKER = textwrap.dedent(
    """
    import sqlite3, sys, time
    db = sqlite3.connect(sys.argv[1], isolation_level=None, timeout=30)
    db.execute("BEGIN EXCLUSIVE")
    print("locked", flush=True)
    time.sleep(float(sys.argv[2]))
    db.execute("COMMIT")
    """
)

STEADY_WRITER = textwrap.dedent(
    """
    import sqlite3, sys, time
    db = sqlite3.connect(sys.argv[1], isolation_level=None, timeout=30)
    db.execute("CREATE TABLE IF NOT EXISTS other_program (at REAL)")
    end = time.monotonic() + float(sys.argv[2])
    while time.monotonic() < end:
        db.execute("BEGIN IMMEDIATE")
        db.execute("INSERT INTO other_program VALUES (?)", [time.time()])
        time.sleep(0.01)  # hold the write lock a little, as a real program would
        db.execute("COMMIT")
        time.sleep(0.04)  # 20 write transactions per second
    """
)


def test_a_10_s_external_lock_loses_nothing_stalls_nothing_and_answers_503(served):
    racer = Racer(f"{served.ws}?token={served.participant('locked', trials_per_controller=1)}").start()
    racer.wait_running(5)
    locker = subprocess.Popen(
        [sys.executable, "-c", LOCKER, str(served.db), "10"], stdout=subprocess.PIPE, text=True
    )
    assert locker.stdout.readline().strip() == "locked"
    locked_at = time.monotonic()
    answers = []
    while time.monotonic() - locked_at < 7:
        asked = time.monotonic()
        answer = served.api.post("/api/participants", json={"id": f"during{len(answers)}", "practice": 0})
        answers.append((answer.status_code, answer.headers.get("retry-after"), time.monotonic() - asked))
    stats_during = served.api.get("/api/store").json()
    assert locker.wait(timeout=30) == 0
    time.sleep(2.0)  # the held rows are written
    log = racer.stop()
    assert {(code, retry) for code, retry, _ in answers} == {(503, "2")}
    assert max(seconds for _, _, seconds in answers) < 5.0
    assert check_nothing_lost(served, "locked", log) >= 60  # 12 s and more at 5 Hz
    (trial_id,) = served.rows("SELECT max(id) FROM trials WHERE participant_id = 'locked'")[0]
    late = served.rows("SELECT max(lateness_s) FROM ticks WHERE trial_id = ?", trial_id)[0][0]
    # a race waiting on the lock would begin a tick ~10 s late; the load of a shared machine gives
    # a few hundred ms at worst (the lateness targets are the benchmark's business)
    assert late < 1.0, f"the race stalled while the database was locked: a tick began {late:.2f} s late"
    stats = served.api.get("/api/store").json()
    assert stats_during["pending_rows"] > 0 and stats["dropped_rows"] == 0 and stats["lock_retries"] > 0
    assert stats["longest_wait_s"] >= 9.0
    print(f"writer under a 10 s lock: {json.dumps(stats)}")
    created = served.api.post("/api/participants", json={"id": "after_lock", "practice": 0})
    assert created.status_code == 201
    assert not served.rows("SELECT 1 FROM participants WHERE id LIKE 'during%'")


def test_another_programs_steady_writes_lose_nothing(served):
    racer = Racer(f"{served.ws}?token={served.participant('steady', trials_per_controller=1)}").start()
    racer.wait_running(3)
    writer = subprocess.run([sys.executable, "-c", STEADY_WRITER, str(served.db), "6"], timeout=60)
    assert writer.returncode == 0
    log = racer.stop()
    assert check_nothing_lost(served, "steady", log) >= 30
    assert served.rows("SELECT count(*) FROM other_program")[0][0] >= 30  # it wrote all along (20/s asked)


FLOODER = textwrap.dedent(
    """
    import json, sys, threading, time
    from websockets.exceptions import ConnectionClosed, InvalidStatus
    from websockets.sync.client import connect
    sockets, refused, handshakes_refused = [], [], []
    opening = time.monotonic()
    for _ in range(50):
        try:
            ws = connect(sys.argv[1])
        except InvalidStatus as no:  # beyond the participant's budget of socket opens
            handshakes_refused.append(no.response.status_code)
            continue
        try:
            ws.recv(timeout=10)  # the state, or the close of a refused socket
            sockets.append(ws)
        except ConnectionClosed as closed:
            refused.append([closed.rcvd.code, closed.rcvd.reason])
    pongs, errors, closes = [0], [0], []
    stop = time.monotonic() + float(sys.argv[2])

    def flood(ws):
        try:
            while time.monotonic() < stop:
                for _ in range(50):
                    ws.send('{"type": "ping"}')
                time.sleep(0.001)
        except ConnectionClosed:
            pass

    def drain(ws):
        # until the server ends the socket: a flooding one can only be closed once the sender,
        # blocked on a full send buffer, lets the close handshake through (up to the close timeout)
        while time.monotonic() < stop + 20:
            try:
                message = json.loads(ws.recv(timeout=0.25))
            except TimeoutError:
                continue
            except ConnectionClosed as closed:
                closes.append([closed.rcvd.code, closed.rcvd.reason] if closed.rcvd else None)
                return
            quiet = 0
            pongs[0] += message == {"type": "pong"}
            errors[0] += message["type"] == "error"

    opened_s = time.monotonic() - opening
    started = time.monotonic()
    threads = [threading.Thread(target=f, args=(ws,)) for ws in sockets for f in (flood, drain)]
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join()
    result = {"accepted": len(sockets), "refused": refused, "pongs": pongs[0], "errors": errors[0]}
    result["closes"] = closes
    result["handshakes_refused"], result["opened_s"] = handshakes_refused, opened_s
    result["seconds"] = time.monotonic() - started
    for ws in sockets:
        ws.close()
    print(json.dumps(result))
    """
)


def test_a_socket_flood_is_limited_per_participant_and_spares_the_others(served):
    flooder = served.participant("flooder", trials_per_controller=1)
    racer = Racer(f"{served.ws}?token={served.participant('bystander', trials_per_controller=1)}").start()
    racer.wait_running(3)
    attack = [sys.executable, "-c", FLOODER, f"{served.ws}?token={flooder}", "4"]
    flood = json.loads(subprocess.run(attack, capture_output=True, text=True, timeout=120, check=True).stdout)
    time.sleep(0.5)
    log = racer.stop()
    # a participant opens 6 sockets at once, then one per 2 s (OpenBudget): the rest of the 50 are
    # refused in the handshake; one page drives: each accepted one is taken over by the next
    accepted = flood["accepted"]
    assert OPENS_BURST <= accepted <= OPENS_BURST + math.ceil(flood["opened_s"] * OPENS_PER_S), flood
    assert flood["refused"] == [] and flood["handshakes_refused"] == [403] * (50 - accepted)
    taken_over = [4409, "this link was opened in another tab or window, which drives now"]
    flood_close = [1008, "too many messages (more than 120 per second): connection closed"]
    assert sorted(flood["closes"], key=str) == sorted([taken_over] * (accepted - 1) + [flood_close], key=str)
    # one budget for the participant: the burst plus 120 per second, each a pong
    assert 0 < flood["pongs"] <= 480 + 120 * flood["seconds"], flood
    assert flood["errors"] >= 1
    check_nothing_lost(served, "bystander", log)
    (trial_id,) = served.rows("SELECT max(id) FROM trials WHERE participant_id = 'bystander'")[0]
    lateness = sorted(
        r[0] * 1e3 for r in served.rows("SELECT lateness_s FROM ticks WHERE trial_id = ?", trial_id)
    )
    print(
        f"bystander tick lateness under the flood [ms]: p50 {lateness[len(lateness) // 2]:.1f} max {lateness[-1]:.1f}"
    )
    assert lateness[-1] < 1000.0, "the bystander's race stalled"  # the targets: bench-server


def test_only_a_consenting_participant_races_and_status_changes_close_the_socket(served):
    for pid, how in (("fresh", None), ("declines", False)):
        token = served.participant(pid, consent=False, trials_per_controller=1)
        if how is False:
            headers = {"Authorization": f"Bearer {token}"}
            form = httpx.get(f"{served.http}/api/me/consent", headers=headers).json()
            answer = {"agree": False, "text_sha256": form["text_sha256"]}
            httpx.post(f"{served.http}/api/me/consent", json=answer, headers=headers).raise_for_status()
        with pytest.raises(InvalidStatus) as refused, connect(f"{served.ws}?token={token}"):
            pass
        assert refused.value.response.status_code == 403
    # withdrawn mid-race: the socket closes with a reason, the trial is aborted, nothing more stored
    racer = Racer(f"{served.ws}?token={served.participant('withdraws', trials_per_controller=1)}").start()
    racer.wait_running(3)
    assert served.api.patch("/api/participants/withdraws", json={"status": "withdrawn"}).status_code == 200
    log = racer.join(timeout=20)
    assert (log.close_code, log.close_reason) == (
        4403,
        "you withdrew from the study; nothing more is recorded",
    )
    served.settle("withdraws")
    assert served.rows("SELECT status, abort_reason FROM trials WHERE participant_id = 'withdraws'") == [
        ("aborted", "you withdrew from the study; nothing more is recorded")
    ]
    with pytest.raises(InvalidStatus), connect(f"{served.ws}?token={racer.url.split('token=')[1]}"):
        pass
    assert served.rows("SELECT count(*) FROM trials WHERE participant_id IN ('fresh', 'declines')") == [(0,)]


def test_a_retired_token_or_a_deleted_participant_loses_its_open_socket(served):
    token = served.participant("relinked", trials_per_controller=1)
    racer = Racer(f"{served.ws}?token={token}").start()
    racer.wait_running(2)
    assert served.api.post("/api/participants/relinked/link").status_code == 200
    log = racer.join(timeout=20)
    assert (log.close_code, log.close_reason) == (
        4403,
        "this join link was replaced by a new one: ask the experimenter",
    )
    served.settle("relinked")
    with pytest.raises(InvalidStatus), connect(f"{served.ws}?token={token}"):
        pass
    racer = Racer(f"{served.ws}?token={served.participant('deleted', trials_per_controller=1)}").start()
    racer.wait_running(2)
    assert served.api.delete("/api/participants/deleted", params={"confirm": "deleted"}).status_code == 200
    log = racer.join(timeout=20)
    assert (log.close_code, log.close_reason) == (4403, "the experimenter removed you from the study")
    assert served.rows("SELECT count(*) FROM trials WHERE participant_id = 'deleted'") == [(0,)]


def test_a_3_s_stall_of_a_60_hz_client_is_not_called_a_flood(served):
    url = f"{served.ws}?token={served.participant('stalls', trials_per_controller=1)}"
    client = subprocess.Popen(
        [sys.executable, "-m", "tests.support.racer", url, "9"], cwd=ROOT, stdout=subprocess.PIPE, text=True
    )
    time.sleep(3.0)  # racing by now
    client.send_signal(signal.SIGSTOP)
    time.sleep(3.0)
    client.send_signal(signal.SIGCONT)
    out, _ = client.communicate(timeout=60)
    from tests.support.racer import RaceLog

    log = RaceLog(**json.loads(out))
    assert log.errors == []
    assert len(log.sent) >= 60 * 5  # the backlog went out after the stall: about 9 s of 60 Hz
    check_nothing_lost(served, "stalls", log)


def test_no_token_in_the_log_and_bodies_limited_before_parsing(served):
    token = served.participant("logged", trials_per_controller=1)
    assert httpx.get(f"{served.http}/join", params={"token": token}).status_code == 200
    with connect(f"{served.ws}?token={token}") as ws:
        ws.recv(timeout=10)
    huge = b'{"id": "' + b"x" * (24 * 1024 * 1024) + b'"}'
    asked = time.monotonic()
    answer = httpx.post(f"{served.http}/api/participants", content=huge, timeout=60)
    assert answer.status_code == 413 and time.monotonic() - asked < 5

    def chunks():
        for _ in range(100):
            yield b"x" * 65536

    assert httpx.post(f"{served.http}/api/participants", content=chunks(), timeout=60).status_code == 413
    time.sleep(0.5)
    log = served.log_path.read_text()
    assert "GET /join?token=<redacted>" in log and "/ws?token=<redacted>" in log
    for secret in (token, served.token):
        assert secret not in log


def test_security_headers_and_a_same_origin_playback_path(served):
    for path in (
        "/dashboard",
        f"/join?token={served.participant('headers', trials_per_controller=1)}",
        "/viser-client/",
    ):
        answer = httpx.get(f"{served.http}{path}")
        assert answer.status_code == 200, path
        policy = answer.headers["content-security-policy"]
        if path == "/viser-client/":  # framed by the page under the server's other host name
            port = served.http.rsplit(":", 1)[1]
            assert f"frame-ancestors 'self' http://*:{port} https://*:{port};" in policy
            assert "x-frame-options" not in answer.headers
        else:
            assert "frame-ancestors 'self';" in policy
            assert answer.headers["x-frame-options"] == "SAMEORIGIN"
        assert answer.headers["x-content-type-options"] == "nosniff"
        assert answer.headers["referrer-policy"] == "no-referrer"
    evil_blob = "blob:http://evil.example/0b9e"
    for bad in ("https://evil.example/x.viser", "//evil.example/x.viser", "javascript:alert(1)", evil_blob):
        assert httpx.get(f"{served.http}/viser-client/", params={"playbackPath": bad}).status_code == 400
    for good in ("/api/trials/1/replay.viser", f"blob:{served.http}/0b9e"):  # the dashboard's blob URL
        assert httpx.get(f"{served.http}/viser-client/", params={"playbackPath": good}).status_code == 200


def test_concurrent_creation_keeps_numbers_seeds_and_the_balance(served):
    def create(start: int) -> list[int]:
        with httpx.Client(base_url=served.http, headers={"Authorization": f"Bearer {served.token}"}) as http:
            return [
                http.post(
                    "/api/participants", json={"id": f"cb{i:03d}", "trials_per_controller": 1}
                ).status_code
                for i in range(start, 200, 8)
            ]

    threads, codes = [], []
    for start in range(8):
        threads.append(threading.Thread(target=lambda s=start: codes.extend(create(s))))
        threads[-1].start()
    for thread in threads:
        thread.join()
    assert codes.count(201) == 200
    rows = served.rows("SELECT seed, first FROM plans WHERE participant_id LIKE 'cb%'")
    assert len({seed for seed, _ in rows}) == 200
    firsts = [first for _, first in rows]
    assert abs(firsts.count("mixed") - firsts.count("conventional")) <= 1


def test_an_unknown_profile_is_refused_and_a_missing_wheel_is_told_to_the_page(served):
    refused = served.api.post("/api/participants", json={"id": "badwheel", "input_source": "pygame:nope"})
    assert refused.status_code == 422 and "unknown device profile 'nope'" in refused.text
    token = served.participant("nowheel", input_source="pygame:logitech_g29", trials_per_controller=1)
    with connect(f"{served.ws}?token={token}") as ws:
        first, told = json.loads(ws.recv(timeout=10)), json.loads(ws.recv(timeout=10))
        assert first["phase"] == "ready" and told["type"] == "error" and "cannot be used" in told["message"]
        ws.send(json.dumps({"type": "start"}))
        answer = json.loads(ws.recv(timeout=10))
        assert answer["type"] == "error" and answer["message"].startswith("cannot start: the wheel")
        ws.send(json.dumps({"type": "ping"}))
        assert json.loads(ws.recv(timeout=10)) == {"type": "pong"}  # the socket lives on
    assert served.rows("SELECT count(*) FROM trials WHERE participant_id = 'nowheel'") == [(0,)]


def test_sockets_are_not_compressed_even_when_the_client_offers_it(served):
    """A 60 Hz input message is ~150 bytes: inflating each one only costs the server time."""
    token = served.participant("plain", trials_per_controller=1)
    with connect(f"{served.ws}?token={token}", compression="deflate") as ws:
        assert "permessage-deflate" in ws.request.headers["Sec-WebSocket-Extensions"]
        assert ws.response.headers.get("Sec-WebSocket-Extensions") is None
        assert json.loads(ws.recv(timeout=10))["type"] == "state"

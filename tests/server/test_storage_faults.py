"""A database that stops taking writes stops the race, loudly, and loses nothing already written.

Against a real ``racelab serve`` process: a full disk (a small tmpfs, filled during a race), a
read-only database (its files made immutable during a race: SQLite's ``-shm`` mapping would kill
the process with SIGBUS), and a database file deleted during a race. In each case the participant
is told, the experimenter's live view says why, API writes answer 507 / 503 with the reason,
starts are refused, no trial stays 'running' once the database is back, and every step the
participant saw is stored.
"""

from __future__ import annotations

import errno
import sqlite3
import subprocess
import time
from pathlib import Path

import pytest
from websockets.exceptions import ConnectionClosed

from tests.server.test_faults import DT, Served
from tests.support.join_page import wait_for
from tests.support.racer import Racer
from tests.support.sockets import connect


def fill(path: Path) -> int:
    """Write ``path`` until its disk is full; the bytes written."""
    written, block = 0, b"\0" * 65536
    with path.open("wb", buffering=0) as out:
        while True:
            try:
                written += out.write(block)
            except OSError as error:
                assert error.errno == errno.ENOSPC, error
                return written


def steps_of(db: Path, pid: str) -> tuple[int, str, str | None, int, list[int]]:
    """The participant's last trial: id, status, abort reason, steps, and its stored tick steps."""
    connection = sqlite3.connect(f"file:{db}?mode=ro", uri=True)
    try:
        trial_id, status, reason, steps = connection.execute(
            "SELECT id, status, abort_reason, steps FROM trials WHERE participant_id = ? ORDER BY id DESC",
            [pid],
        ).fetchone()
        ticks = [
            r[0]
            for r in connection.execute("SELECT step FROM ticks WHERE trial_id = ? ORDER BY step", [trial_id])
        ]
    finally:
        connection.close()
    return trial_id, status, reason, steps, ticks


def start_refusal(served: Served, token: str) -> str:
    """The error a start gets now (or why the socket is closed when the database cannot be read)."""
    try:
        with connect(f"{served.ws}?token={token}") as ws:
            ws.recv(timeout=10)
            ws.send('{"type": "start"}')
            while True:
                message = ws.recv(timeout=10)
                if '"type":"error"' in message.replace(" ", ""):
                    return message
    except ConnectionClosed as closed:
        assert closed.rcvd.code == 4503, closed
        return f"cannot start: {closed.rcvd.reason}"


def check_seen_steps_stored(db: Path, pid: str, racer: Racer) -> tuple[int, str, str | None]:
    """Every step the participant saw is stored, with no gap; the trial's id, status and reason."""
    trial_id, status, reason, steps, ticks = steps_of(db, pid)
    assert ticks == list(range(len(ticks))) and len(ticks) == steps
    seen = {round(t / DT) - 1 for t in racer.log.running_t if t > 0}
    assert seen <= set(ticks), (sorted(seen - set(ticks))[:5], len(ticks))
    return trial_id, status, reason


@pytest.fixture
def small_disk(tmp_path):
    """A 6 MiB tmpfs, unmounted after the test."""
    disk = tmp_path / "disk"
    disk.mkdir()
    subprocess.run(["mount", "-t", "tmpfs", "-o", "size=6m", "tmpfs", str(disk)], check=True)
    yield disk
    subprocess.run(["umount", "-l", str(disk)], check=False)


def test_a_full_disk_stops_the_race_loudly_and_loses_nothing(tmp_path, small_disk):
    served = Served(tmp_path, db=small_disk / "racelab.db", options=("--min-free-mib", "1"))
    try:
        token = served.participant("full", trials_per_controller=2)
        racer = Racer(f"{served.ws}?token={token}").start()
        racer.wait_running(5)
        filler = small_disk / "filler"
        fill(filler)
        wait_for(lambda: racer.log.aborted, timeout=30, what="the race to stop")
        assert "the disk is full" in racer.log.aborted[-1], racer.log.aborted
        store = served.api.get("/api/dashboard/live").json()["store"]
        assert store["fault_kind"] == "full" and "the disk is full" in store["fault"]
        made = served.api.post("/api/participants", json={"id": "later", "practice": 0})
        assert made.status_code == 507 and "the disk is full" in made.json()["detail"], made.text
        assert "cannot start" in start_refusal(served, token)
        racer.stop()
        assert served.rows("SELECT status FROM trials WHERE participant_id = 'full'") == [("running",)]

        filler.unlink()  # space again: what was held is written, and the trial is marked
        served.settle("full")
        _, status, reason = check_seen_steps_stored(served.db, "full", racer)
        assert status == "aborted" and "the disk is full" in reason
        assert served.api.get("/api/store").json()["dropped_rows"] == 0
        wait_for(
            lambda: served.api.get("/api/store").json()["fault"] is None,
            timeout=10,
            what="the fault to clear",
        )
        again = Racer(f"{served.ws}?token={token}").start()  # and the next race runs
        again.wait_running(3)
        again.stop()
    finally:
        log = served.stop()
    assert "Traceback" not in log and log.count("cannot be written: the disk is full") == 1, log[-3000:]


def immutable(paths: list[Path], on: bool) -> None:
    for path in paths:
        if path.exists():
            subprocess.run(["chattr", "+i" if on else "-i", str(path)], check=True)


def test_a_read_only_database_is_an_error_not_a_sigbus(tmp_path):
    served = Served(tmp_path)
    files = [served.db, served.db.with_name("racelab.db-wal"), served.db.with_name("racelab.db-shm")]
    try:
        token = served.participant("ro", trials_per_controller=2)
        racer = Racer(f"{served.ws}?token={token}").start()
        racer.wait_running(5)
        immutable(files, True)
        try:
            wait_for(lambda: racer.log.aborted, timeout=30, what="the race to stop")
            assert "read-only" in racer.log.aborted[-1], racer.log.aborted
            made = served.api.post("/api/participants", json={"id": "later", "practice": 0})
            assert made.status_code == 503 and "read-only" in made.json()["detail"], made.text
            assert "cannot start" in start_refusal(served, token)
            racer.stop()
            time.sleep(1.0)
            assert served.process.poll() is None, "the server died"
        finally:
            immutable(files, False)
        served.settle("ro")
        _, status, reason = check_seen_steps_stored(served.db, "ro", racer)
        assert status == "aborted" and "read-only" in reason
    finally:
        log = served.stop()
    assert "Fatal Python error" not in log and "Traceback" not in log, log[-3000:]


def test_a_deleted_database_file_is_noticed_and_its_data_copied(tmp_path):
    served = Served(tmp_path)
    try:
        token = served.participant("gone", trials_per_controller=2)
        racer = Racer(f"{served.ws}?token={token}").start()
        racer.wait_running(5)
        served.db.unlink()
        wait_for(lambda: racer.log.aborted, timeout=30, what="the race to stop")
        assert "deleted or replaced" in racer.log.aborted[-1]
        racer.stop()
        made = served.api.post("/api/participants", json={"id": "later", "practice": 0})
        assert made.status_code == 503 and "deleted or replaced" in made.json()["detail"]
        assert served.api.get("/api/participants").status_code == 503  # reads too: no new empty file
        assert "cannot start" in start_refusal(served, token)
        assert not served.db.exists()
        (copy,) = served.db.parent.glob("racelab.recovered-*.db")
        # the copy holds the participant and the trial up to the deletion, every step seen before it
        _, status, _, steps, ticks = steps_of(copy, "gone")
        assert status == "running" and ticks == list(range(steps or len(ticks))) and ticks
        seen_before = {round(t / DT) - 1 for t in racer.log.running_t[:5] if t > 0}
        assert seen_before <= set(ticks)
        assert served.process.poll() is None
    finally:
        log = served.stop()
    lines = [
        line for line in log.splitlines() if "was deleted or replaced" in line and "cannot be written" in line
    ]
    assert len(lines) == 1 and "copied to" in lines[0], log[-3000:]

"""Erasing a participant's data on a real server: DELETE /api/participants/{id}/data leaves none of
it in the bytes of the SQLite file or its WAL, keeps a tombstone, and spares everyone else."""

from __future__ import annotations

import sqlite3
from pathlib import Path

import httpx
import pytest

from tests.support.driver import SHORT_TRIALS, ScriptedParticipant
from tests.support.live import LiveServer, give_consent, server_config

NOTES = "NOTE-zqx7731-erase-me"
"""Notes of the erased participant: a string nothing else in the file holds."""

PAD = "SeededPad-QX93-only-e01"
"""The erased participant's calibrated gamepad id (stored in the calibration JSON)."""

CENTRE = 0.0123456789
"""A seeded steering centre reading of that calibration."""

KEPT = "NOTE-kept-p02-4410"
"""Notes of the participant who stays."""

CALIBRATION = {
    "device": "gamepad",
    "gamepad_id": PAD,
    "steering": {"control": {"kind": "axis", "index": 0}, "centre": CENTRE, "left": -1.0, "right": 1.0},
    "throttle": {"control": {"kind": "axis", "index": 2}, "rest": 1.0, "pressed": -1.0},
    "brake": {"control": {"kind": "axis", "index": 3}, "rest": 1.0, "pressed": -1.0},
}


def file_bytes(db: Path) -> bytes:
    """The raw bytes of the database file and of its -wal file (empty when there is none)."""
    wal = db.with_name(db.name + "-wal")
    return db.read_bytes() + (wal.read_bytes() if wal.exists() else b"")


def secrets_in(raw: bytes) -> set[str]:
    return {s for s in (NOTES, PAD, repr(CENTRE)) if s.encode() in raw}


@pytest.fixture
def server(tmp_path):
    config = server_config(tmp_path, settings_overrides=SHORT_TRIALS)
    with LiveServer(config) as live:
        yield live


def enrol(http: httpx.Client, base: str, person: str, notes: str) -> str:
    made = http.post("/api/participants", json={"id": person, "practice": 0, "trials_per_controller": 1})
    assert made.status_code == 201, made.text
    token = give_consent(base, made.json()["token"])
    assert http.patch(f"/api/participants/{person}", json={"notes": notes}).status_code == 200
    return token


def test_erasing_leaves_no_byte_of_the_data_in_the_file_and_keeps_a_tombstone(server):
    db = Path(server.config.db)
    with server.client() as http:
        token = enrol(http, server.http, "e01", NOTES)
        saved = httpx.put(
            f"{server.http}/api/me/calibration",
            json=CALIBRATION,
            headers={"Authorization": f"Bearer {token}"},
            timeout=30,
        )
        assert saved.status_code == 200, saved.text
        ScriptedParticipant(f"{server.ws}?token={token}", trials=1, wait_for_go=False).start().join()
        enrol(http, server.http, "p02", KEPT)
        server.state.store.flush()
        before = (
            sqlite3.connect(db)
            .execute(
                "SELECT (SELECT count(*) FROM trials WHERE participant_id = 'e01'), "
                "(SELECT count(*) FROM ticks JOIN trials ON trials.id = ticks.trial_id "
                "WHERE participant_id = 'e01'), "
                "(SELECT count(*) FROM inputs WHERE participant_id = 'e01')"
            )
            .fetchone()
        )
        assert before[0] == 1 and before[1] > 0 and before[2] > 0
        assert secrets_in(file_bytes(db)) == {NOTES, PAD, repr(CENTRE)}  # the test can fail

        unconfirmed = http.delete("/api/participants/e01/data", params={"confirm": "p02"})
        assert unconfirmed.status_code == 400 and "confirm" in unconfirmed.json()["detail"]
        erased = http.delete("/api/participants/e01/data", params={"confirm": "e01"})
        assert erased.status_code == 200, erased.text
        rows = erased.json()["deleted_rows"]
        assert rows["trials"] == 1 and rows["ticks"] == before[1] and rows["inputs"] == before[2]

        assert secrets_in(file_bytes(db)) == set()
        wal = db.with_name(db.name + "-wal")
        assert not wal.exists() or wal.stat().st_size == 0  # truncated by the checkpoint
        assert KEPT.encode() in file_bytes(db)

        tombstone = http.get("/api/participants/e01").json()
        assert tombstone["status"] == "deleted" and tombstone["notes"] == ""
        assert tombstone["consent"] is None and tombstone["calibration"] is None
        assert tombstone["trials"] == [] and tombstone["plan"]["trials_per_controller"] == 1
        assert http.get("/api/participants/p02").json()["notes"] == KEPT
        assert http.get("/api/results").json()["participants"] == {"active": 1, "deleted": 1}
        again = http.delete("/api/participants/e01/data", params={"confirm": "e01"})
        assert again.status_code == 409
        assert http.patch("/api/participants/e01", json={"notes": "x"}).status_code == 409
        old_link = httpx.get(
            f"{server.http}/api/me/setup", headers={"Authorization": f"Bearer {token}"}, timeout=30
        )
        assert old_link.status_code == 403 and "unknown participant token" in old_link.text
        # the next participant still gets the next number: the tombstone's counts
        made = http.post("/api/participants", json={"id": "p03", "practice": 0, "trials_per_controller": 1})
        assert made.status_code == 201
        counter = sqlite3.connect(db).execute("SELECT value FROM counters").fetchone()[0]
        assert counter == 3


def test_erasing_refuses_an_unknown_or_simulated_participant(server):
    with server.client() as http:
        assert http.delete("/api/participants/nobody/data", params={"confirm": "nobody"}).status_code == 404
        server.state.store.ensure_sim_participant()
        assert http.delete("/api/participants/sim/data", params={"confirm": "sim"}).status_code == 422


def test_the_writer_erases_with_zeros_whatever_sqlite_was_built_with(server):
    """Debian's SQLite (3.40) is built with SECURE_DELETE on, so the bytes test above passes on it
    without the pragma; the writer's connection sets it for builds that are not."""
    store = server.state.store
    assert store._call(lambda db: db.execute("PRAGMA secure_delete").fetchone()[0], "pragma") == 1


def test_erasing_mid_race_leaves_nothing_behind(tmp_path):
    """The race is stopped and its session forgotten first; ticks still on their way are refused
    (their trial is gone), so no row of the participant comes back after the erasure."""
    import time

    config = server_config(tmp_path, settings_overrides=["trial.duration_s=60"])
    with LiveServer(config) as server, server.client() as http:
        token = enrol(http, server.http, "e02", NOTES)
        driver = ScriptedParticipant(f"{server.ws}?token={token}", trials=1, wait_for_go=False).start()
        db = sqlite3.connect(config.db)
        query = "SELECT count(*) FROM ticks JOIN trials ON trials.id = ticks.trial_id WHERE participant_id = 'e02'"
        give_up = time.monotonic() + 60
        while db.execute(query).fetchone()[0] < 30:  # racing, with ticks on disk
            assert time.monotonic() < give_up, "the race did not start"
            time.sleep(0.05)
        assert db.execute("SELECT status FROM trials WHERE participant_id = 'e02'").fetchone() == ("running",)
        erased = http.delete("/api/participants/e02/data", params={"confirm": "e02"})
        assert erased.status_code == 200, erased.text
        with pytest.raises(Exception):  # noqa: B017 - the server closed its socket mid-race
            driver.join()
        server.state.store.flush()
        for table in ("trials", "inputs", "page_sessions"):
            assert db.execute(f"SELECT count(*) FROM {table} WHERE participant_id = 'e02'").fetchone()[0] == 0
        assert db.execute("SELECT count(*) FROM ticks").fetchone()[0] == 0
        assert db.execute("SELECT count(*) FROM decisions").fetchone()[0] == 0
        db.close()
        assert secrets_in(file_bytes(Path(config.db))) == set()

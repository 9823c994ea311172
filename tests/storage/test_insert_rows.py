"""The writer's prepared-statement insert stores exactly what sqlite-utils' insert_all stores."""

from __future__ import annotations

import math
import sqlite3

import pytest
from sqlite_utils import Database

from app.storage.writer import insert_rows


def _table(db: Database, name: str) -> None:
    db.execute(f"CREATE TABLE {name} (trial_id INTEGER, n INTEGER, phase TEXT, steering REAL, raw TEXT)")


def _rows(n: int) -> list[dict]:
    return [
        {
            "trial_id": 7,
            "n": i,
            "phase": "running",
            "steering": i / 3,
            "raw": '{"axes": [0.5]}' if i % 2 else None,
        }
        for i in range(n)
    ]


def test_same_columns_store_what_insert_all_stores(tmp_path):
    db = Database(tmp_path / "x.db")
    _table(db, "fast")
    _table(db, "reference")
    rows = [*_rows(50), {"trial_id": 7, "n": 50, "phase": "x", "steering": math.nan, "raw": None}]
    insert_rows(db, "fast", [dict(r) for r in rows])
    db["reference"].insert_all([dict(r) for r in rows])
    fast = db.execute("SELECT * FROM fast ORDER BY n").fetchall()
    assert fast == db.execute("SELECT * FROM reference ORDER BY n").fetchall()
    assert len(fast) == 51 and fast[1] == (7, 1, "running", 1 / 3, '{"axes": [0.5]}')
    assert fast[50][3] is None  # NaN is stored as NULL by both


def test_rows_with_other_columns_or_order_all_stored(tmp_path):
    db = Database(tmp_path / "x.db")
    _table(db, "t")
    rows = _rows(3) + [
        {"n": 3, "trial_id": 7},
        {"raw": None, "n": 4, "trial_id": 7, "phase": "a", "steering": 0.0},
    ]
    insert_rows(db, "t", rows)
    stored = db.execute("SELECT trial_id, n, phase FROM t ORDER BY n").fetchall()
    assert stored == [(7, 0, "running"), (7, 1, "running"), (7, 2, "running"), (7, 3, None), (7, 4, "a")]


def test_a_value_sqlite_cannot_bind_fails_as_a_database_error(tmp_path):
    """The writer then falls back to one row at a time (sqlite-utils, which encodes it as JSON)."""
    db = Database(tmp_path / "x.db")
    _table(db, "t")
    rows = _rows(2)
    rows[1]["raw"] = {"axes": [1.0]}
    with pytest.raises(sqlite3.DatabaseError):
        insert_rows(db, "t", rows)


def test_no_rows_is_nothing(tmp_path):
    db = Database(tmp_path / "x.db")
    _table(db, "t")
    insert_rows(db, "t", [])
    assert db.execute("SELECT count(*) FROM t").fetchone() == (0,)

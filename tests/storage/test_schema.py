"""Migrations are numbered and applied once; the data dictionary names exactly the real columns."""

from __future__ import annotations

import re
import sqlite3
from pathlib import Path

from sqlite_utils import Database

from app.storage.schema import COLUMNS, JSON_COLUMNS, MIGRATION_SET, MIGRATIONS, SECRET_COLUMNS, migrate
from app.storage.store import Store


def _applied(path: Path) -> list[tuple[str, str]]:
    with sqlite3.connect(path) as conn:
        return conn.execute(
            "SELECT name, applied_at FROM _sqlite_migrations WHERE migration_set = ? ORDER BY id",
            [MIGRATION_SET],
        ).fetchall()


def _real_columns(conn: sqlite3.Connection) -> dict[str, set[str]]:
    tables = [
        r[0]
        for r in conn.execute(
            "SELECT name FROM sqlite_master WHERE type = 'table' AND name NOT LIKE 'sqlite_%'"
        )
    ]
    return {t: {r[1] for r in conn.execute(f"PRAGMA table_info({t})")} for t in tables}


def test_migrations_are_numbered_in_order():
    names = [m.name for m in MIGRATIONS.pending(Database(memory=True))]
    assert len(names) >= 1 and names[0].startswith("0001_")
    for name in names:
        assert re.fullmatch(r"[0-9]{4}_[a-z0-9_]+", name), name
    # strictly increasing; a number may be left free for a migration of a branch not merged yet
    numbers = [int(name[:4]) for name in names]
    assert numbers == sorted(set(numbers)), names


def test_migrations_apply_once_and_reopen_is_idempotent(db_path):
    Store(db_path).close()
    first = _applied(db_path)
    assert [name for name, _ in first] == [m.name for m in MIGRATIONS._migrations]
    Store(db_path).close()
    Store(db_path).close()
    assert _applied(db_path) == first  # same rows, same applied_at: nothing re-ran


def test_migrate_returns_only_pending():
    db = Database(memory=True)
    assert migrate(db) == [m.name for m in MIGRATIONS._migrations]
    assert migrate(db) == []


def test_store_creates_missing_folder_and_uses_wal(tmp_path):
    path = tmp_path / "a" / "b" / "x.sqlite"
    with Store(path):
        assert path.exists()
        with sqlite3.connect(path) as conn:
            assert conn.execute("PRAGMA journal_mode").fetchone()[0] == "wal"


def test_every_real_column_is_documented_and_vice_versa(store):
    with sqlite3.connect(store.path) as conn:
        real = _real_columns(conn)
    documented = {table: set(columns) for table, columns in COLUMNS.items()}
    assert real == documented


def test_every_meaning_says_its_unit():
    for table, columns in COLUMNS.items():
        for column, meaning in columns.items():
            assert re.search(r"\[[^\]]+\]", meaning), f"{table}.{column} has no [unit]"
            assert len(meaning) > 10, f"{table}.{column} is barely documented"


def test_json_and_secret_columns_exist():
    for groups in (JSON_COLUMNS, SECRET_COLUMNS):
        for table, columns in groups.items():
            assert columns <= set(COLUMNS[table]), table


def test_telemetry_tables_are_keyed_by_trial_and_step(store):
    with sqlite3.connect(store.path) as conn:
        for table in ("ticks", "decisions"):
            pk = [
                r[1] for r in sorted(conn.execute(f"PRAGMA table_info({table})"), key=lambda r: r[5]) if r[5]
            ]
            assert pk == ["trial_id", "step"]
            indexed = [
                [c[2] for c in conn.execute(f"PRAGMA index_info({idx[1]})")]
                for idx in conn.execute(f"PRAGMA index_list({table})")
            ]
            assert ["trial_id", "step"] in indexed

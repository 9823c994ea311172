"""Reading a RaceLab database file without writing it: the export, the report, the analysis and
the dashboard's trial search open it through here."""

from __future__ import annotations

import sqlite3
from pathlib import Path

REQUIRED_TABLES: tuple[str, ...] = ("participants", "plans", "studies", "trials", "ticks", "decisions")
"""Tables every RaceLab database has; a newer one (inputs, questionnaires, answers, protocols,
instruction_views) missing from an older file exports empty."""


class UnreadableDatabase(ValueError):
    """A file that cannot be read as a RaceLab database: missing, damaged or another program's."""


def open_readonly(db: Path) -> sqlite3.Connection:
    """A read-only connection to an existing RaceLab database file; UnreadableDatabase (one line
    naming the file) if it is missing, not a database, or not RaceLab's."""
    path = Path(db)
    if not path.is_file():
        raise UnreadableDatabase(f"database {path} does not exist")
    conn = sqlite3.connect(f"file:{path.resolve()}?mode=ro", uri=True, timeout=10.0)
    try:
        conn.execute("PRAGMA query_only = ON")
        missing = [t for t in REQUIRED_TABLES if not has_table(conn, t)]
    except sqlite3.DatabaseError as error:
        conn.close()
        raise UnreadableDatabase(f"{path} cannot be read as a database: {error}") from None
    if missing:
        conn.close()
        raise UnreadableDatabase(f"{path} is not a RaceLab database (no table {missing[0]})")
    return conn


def has_table(conn: sqlite3.Connection, table: str) -> bool:
    """Whether the database has ``table``."""
    return (
        conn.execute("SELECT 1 FROM sqlite_master WHERE type = 'table' AND name = ?", [table]).fetchone()
        is not None
    )

"""Stored protocol versions: the one a server runs, and the frozen protocol of a database.

A server started with ``--protocol FILE`` stores the file's canonical text (``store_protocol``):
the same text is the same version, a changed text a new version; a version is frozen when the
first participant whose plan came from it starts a trial (``Store.start_trial``), and never
changes after. ``frozen_protocols`` is the plain function a report reads them with.
"""

from __future__ import annotations

import sqlite3
from pathlib import Path
from typing import Any

from app.study.protocol import Protocol


class ProtocolLibrary:
    """The protocol versions of a store, parsed once each (plans name their version)."""

    def __init__(self, store: Any):
        self.store = store
        self._parsed: dict[int, Protocol | None] = {}

    def get(self, version: int | None) -> Protocol | None:
        """The protocol of ``version``, None for None or an unknown version."""
        if version is None:
            return None
        if version not in self._parsed:
            row = self.store.protocol(version)
            self._parsed[version] = Protocol.model_validate_json(row["text"]) if row else None
        return self._parsed[version]


def frozen_protocols(db: Path) -> list[dict[str, Any]]:
    """Every protocol version of the database at ``db`` that is frozen (a participant started
    under it), oldest first: version, name, source, text (canonical JSON), sha256, created_at,
    frozen_at, and participants (ids whose plan came from it). Read-only; [] before migration 0007."""
    from app.storage.readonly import open_readonly

    conn = open_readonly(Path(db))
    conn.row_factory = sqlite3.Row
    try:
        if not conn.execute("SELECT 1 FROM sqlite_master WHERE name = 'protocols'").fetchone():
            return []
        rows = [
            dict(r)
            for r in conn.execute("SELECT * FROM protocols WHERE frozen_at IS NOT NULL ORDER BY version")
        ]
        for row in rows:
            row["participants"] = [
                r[0]
                for r in conn.execute(
                    "SELECT participant_id FROM plans WHERE protocol_version = ? ORDER BY participant_id",
                    [row["version"]],
                )
            ]
        return rows
    finally:
        conn.close()

"""The dashboard's trial list: stored trials filtered in SQL, newest first, without their settings.

Filters: participant, study, controller, opponent kind, outcome (``blocked``, ``collision``,
``overtaken``, or the status ``aborted`` / ``running``) and a start-time range (``started_at``,
UTC). The answer also lists the values each filter can take in the database.
"""

from __future__ import annotations

import json
import sqlite3
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from app.storage.readonly import open_readonly

LIST_COLUMNS = (
    "id",
    "participant_id",
    "study_id",
    "plan_index",
    "practice",
    "controller",
    "opponent_kind",
    "seed",
    "status",
    "outcome",
    "time_s",
    "final_gap",
    "abort_reason",
    "input_health",
    "started_at",
    "finished_at",
)
"""Columns of a listed trial (the full row, with settings, is the telemetry endpoint's)."""

STATUS_OUTCOMES = ("aborted", "invalid", "running")
"""Statuses the outcome filter accepts besides the outcomes themselves."""


@dataclass(frozen=True)
class TrialFilter:
    """What to list; None: no filter. started_from / started_before: timezone-aware datetimes."""

    participant_id: str | None = None
    study_id: int | None = None
    controller: str | None = None
    opponent: str | None = None
    outcome: str | None = None
    started_from: datetime | None = None
    started_before: datetime | None = None

    def where(self) -> tuple[str, list[Any]]:
        """The SQL WHERE clause (or '') and its parameters."""
        clauses, params = [], []
        for column, value in (
            ("participant_id", self.participant_id),
            ("study_id", self.study_id),
            ("controller", self.controller),
            ("opponent_kind", self.opponent),
        ):
            if value is not None:
                clauses.append(f"{column} = ?")
                params.append(value)
        if self.outcome in STATUS_OUTCOMES:
            clauses.append("status = ?")
            params.append(self.outcome)
        elif self.outcome is not None:
            clauses.append("status = 'finished' AND outcome = ?")
            params.append(self.outcome)
        for op, moment in ((">=", self.started_from), ("<", self.started_before)):
            if moment is not None:
                clauses.append(f"started_at {op} ?")
                params.append(_stored_time(moment))
        return (f" WHERE {' AND '.join(clauses)}" if clauses else ""), params


def _stored_time(moment: datetime) -> str:
    """``moment`` as the store writes times: ISO-8601 UTC with milliseconds (compares as text)."""
    return moment.astimezone(UTC).isoformat(timespec="milliseconds")


def _distinct(conn: sqlite3.Connection, column: str) -> list[Any]:
    rows = conn.execute(f"SELECT DISTINCT {column} FROM trials WHERE {column} IS NOT NULL ORDER BY 1")
    return [r[0] for r in rows]


def _json(text: str | None) -> Any:
    """A JSON column's value; None for NULL or text that is not JSON."""
    try:
        return json.loads(text) if text else None
    except ValueError:
        return None


def search_trials(db: Path, chosen: TrialFilter, *, limit: int) -> dict[str, Any]:
    """The newest ``limit`` trials that match, how many match, and every filter's choices."""
    where, params = chosen.where()
    conn = open_readonly(db)
    conn.row_factory = sqlite3.Row
    try:
        total = conn.execute(f"SELECT count(*) FROM trials{where}", params).fetchone()[0]
        rows = conn.execute(
            f"SELECT {', '.join(LIST_COLUMNS)} FROM trials{where} ORDER BY id DESC LIMIT ?", [*params, limit]
        ).fetchall()
        choices = {
            "participants": _distinct(conn, "participant_id"),
            "studies": _distinct(conn, "study_id"),
            "controllers": _distinct(conn, "controller"),
            "opponents": _distinct(conn, "opponent_kind"),
            "outcomes": [*_distinct(conn, "outcome"), *STATUS_OUTCOMES],
        }
    finally:
        conn.close()
    trials = [
        {**dict(r), "practice": bool(r["practice"]), "input_health": _json(r["input_health"])} for r in rows
    ]
    return {"total": total, "shown": len(trials), "trials": trials, "choices": choices}

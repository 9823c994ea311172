"""Export the database as CSV or JSON files, one per table, with a data dictionary.

Tables: ``EXPORT_TABLES`` (participants, plans, studies, trials, trial_chasers, ticks, decisions, inputs,
questionnaires, answers, protocols, instruction_views); token hashes
(``schema.SECRET_COLUMNS``) and the credentials table are never exported. Every export folder
holds ``<table>.<format>``, with the trials ``trial_quality.<format>`` (each human trial's data
quality and whether it counts, ``QUALITY_COLUMNS``: withdrawn participants' trials are exported
and marked there, never left out), ``data_dictionary.<format>`` (table, column, meaning with its
unit, from ``schema.COLUMNS``) and ``export_info.json`` (when, from which file, rows per table).

CSV (RFC 4180: CRLF line ends, a cell holding a line break or a CR is quoted): a header of the
table's columns in database order, then one line per row in primary-key order; NULL is an empty cell, numbers are written in Python's shortest round-trip form
(``str(value)``), JSON columns keep their JSON text. A text cell that starts with ``=``, ``+``,
``-``, ``@``, a tab or a carriage return is written with a leading apostrophe (the OWASP rule
against CSV injection: a spreadsheet would run it as a formula); numbers are written as they are,
negative ones included; the data dictionary says so (``CSV_TEXT_RULE``). JSON: a list of objects per table, JSON
columns parsed into nested values, non-finite numbers (which JSON cannot hold) as null. The database is read through a read-only connection, so a
running server may keep writing.
"""

from __future__ import annotations

import csv
import io
import json
import math
import sqlite3
import zipfile
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any

from app.storage.readonly import UnreadableDatabase, has_table, open_readonly
from app.storage.schema import COLUMNS, JSON_COLUMNS, SECRET_COLUMNS
from app.storage.store import utc_now

EXPORT_TABLES: tuple[str, ...] = (
    "participants",
    "plans",
    "studies",
    "trials",
    "trial_chasers",
    "ticks",
    "decisions",
    "inputs",
    "questionnaires",
    "answers",
    "protocols",
    "instruction_views",
)
"""Tables an export may hold, in the order they are written."""

FORMATS: tuple[str, ...] = ("csv", "json")
"""Export formats."""

DICTIONARY = "data_dictionary"
"""Stem of the data dictionary's file."""


def single_files() -> list[str]:
    """Every file of an export that is served on its own (``GET /api/export/{name}``): each of
    ``EXPORT_TABLES``, the derived ``QUALITY_TABLE`` and the data dictionary, in each format (``trials.csv``, ``trials.json``, ...)."""
    return [f"{stem}.{fmt}" for stem in (*EXPORT_TABLES, QUALITY_TABLE, DICTIONARY) for fmt in FORMATS]


ORDER_BY = {
    "participants": "created_at, id",
    "plans": "participant_id",
    "studies": "id",
    "trials": "id",
    "trial_chasers": "trial_id, chaser",
    "ticks": "trial_id, step",
    "decisions": "trial_id, step",
    "inputs": "trial_id, n",
    "questionnaires": "first_loaded_at, sha256",
    "answers": "id",
    "protocols": "version",
    "instruction_views": "participant_id, shown_at, screen",
}
"""Row order of each exported table."""


QUALITY_TABLE = "trial_quality"
"""The derived file of every human trial's data quality and whether it counts (``quality_rows``)."""

QUALITY_COLUMNS: dict[str, str] = {
    "trial_id": "trial (trials.id) [-]",
    "participant_id": "participant who raced [-]",
    "participant_status": "the participant's status at the export (participants.status): the trials of "
    "a 'withdrawn' participant are exported, marked here, and never count [-]",
    "plan_index": "index of the trial in the participant's plan [-]",
    "controller": "ego controller [-]",
    "practice": "1 for a practice trial [bool]",
    "status": "trials.status: finished, invalid (failed an exclusion rule live), aborted, running [-]",
    "ticks": "ticks the quality record counts [-]; empty without a record (stored before it existed)",
    "stale_share": "share of the ticks whose input was stale (none for 0.5 s) [-]",
    "late_share": "share of the ticks that began later than the rules' late_tick_ms [-]",
    "hidden_share": "share of the ticks during which the race page reported itself hidden [-]",
    "unfocused_share": "share of the ticks during which the race page had no focus [-]",
    "unreported_share": "share of the ticks with no page health report of the last 3 s [-]",
    "connections": "page connections whose input the trial used [-]",
    "rules": "the exclusion rules the trial was judged by, as recorded with it (JSON) [-]",
    "failed": "the rules it fails (JSON list of rule names, app.race.exclusion) [-]",
    "excluded_by": "why it does not count: withdrawn, its status, practice, data_quality or no_outcome; "
    "empty when it counts [-]",
    "counts": "1 if the trial counts in the results, else 0 [bool]",
}
"""The columns of ``trial_quality.<format>``, with their meaning and unit."""


class ExportError(ValueError):
    """A request the export cannot serve: unknown format or table, missing database or folder."""


def _open(db: Path) -> sqlite3.Connection:
    """``open_readonly``, its refusal an ExportError."""
    try:
        return open_readonly(db)
    except UnreadableDatabase as error:
        raise ExportError(str(error)) from None


@dataclass
class ExportSummary:
    """What an export wrote: format, files (names) and rows per table [-]."""

    format: str
    files: list[str] = field(default_factory=list)
    rows: dict[str, int] = field(default_factory=dict)


def check_format(fmt: str) -> str:
    """``fmt`` if it is 'csv' or 'json'; ExportError otherwise."""
    if fmt not in FORMATS:
        raise ExportError(f"unknown export format {fmt!r}; choose csv or json")
    return fmt


def check_tables(tables: Sequence[str] | None) -> tuple[str, ...]:
    """The tables to export (all by default), checked against ``EXPORT_TABLES``, in export order."""
    if tables is None:
        return EXPORT_TABLES
    unknown = [t for t in tables if t not in EXPORT_TABLES]
    if unknown:
        raise ExportError(f"unknown table(s) {', '.join(unknown)}; choose from {', '.join(EXPORT_TABLES)}")
    if not tables:
        raise ExportError("no tables to export")
    return tuple(t for t in EXPORT_TABLES if t in tables)


def exported_columns(conn: sqlite3.Connection, table: str) -> list[str]:
    """The table's columns in database order, secret ones left out."""
    secret = SECRET_COLUMNS.get(table, frozenset())
    if not has_table(conn, table):  # a file from before the table existed
        return [c for c in COLUMNS[table] if c not in secret]
    return [row[1] for row in conn.execute(f"PRAGMA table_info({table})") if row[1] not in secret]


def iter_rows(conn: sqlite3.Connection, table: str) -> Iterator[tuple[Any, ...]]:
    """The exported columns of every row of ``table``, in ``ORDER_BY`` order, as stored."""
    if not has_table(conn, table):
        return
    columns = ", ".join(f'"{c}"' for c in exported_columns(conn, table))
    yield from conn.execute(f"SELECT {columns} FROM {table} ORDER BY {ORDER_BY[table]}")


FORMULA_STARTS = ("=", "+", "-", "@", "\t", "\r")
"""First characters that make a spreadsheet read a text cell as a formula (OWASP)."""

CSV_TEXT_RULE = (
    "CSV files only: a text cell that starts with =, +, -, @, a tab or a carriage return is written with "
    "a leading apostrophe (') so that a spreadsheet does not run it as a formula (the OWASP rule against "
    "CSV injection); drop that apostrophe to get the stored text. Numbers are written as they are."
)
"""How the CSV export writes text cells; a row of the data dictionary."""


def csv_cell(value: Any) -> str:
    """A stored value as a CSV cell: '' for NULL, ``str(value)`` for numbers, text made formula-safe."""
    if value is None:
        return ""
    if isinstance(value, str):
        return "'" + value if value.startswith(FORMULA_STARTS) else value
    return str(value)


def write_csv(conn: sqlite3.Connection, table: str, handle: IO[str]) -> int:
    """Write ``table`` as CSV to a text handle (opened with newline=''); returns the rows written."""
    writer = csv.writer(handle, lineterminator="\r\n")  # RFC 4180: a CR in a cell is quoted
    writer.writerow(exported_columns(conn, table))
    count = 0
    for row in iter_rows(conn, table):
        writer.writerow([csv_cell(v) for v in row])
        count += 1
    return count


def _json_value(value: Any, is_json: bool) -> Any:
    if value is None:
        return None
    if is_json:
        return json.loads(value)
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def write_json(conn: sqlite3.Connection, table: str, handle: IO[str]) -> int:
    """Write ``table`` as a JSON list of objects (JSON columns parsed); returns the rows written."""
    columns = exported_columns(conn, table)
    parsed = JSON_COLUMNS.get(table, frozenset())
    count = 0
    handle.write("[")
    for row in iter_rows(conn, table):
        item = {c: _json_value(v, c in parsed) for c, v in zip(columns, row, strict=True)}
        handle.write(("\n" if count == 0 else ",\n") + json.dumps(item, allow_nan=False))
        count += 1
    handle.write("\n]\n" if count else "]\n")
    return count


def quality_rows(conn: sqlite3.Connection) -> list[dict[str, Any]]:
    """A ``QUALITY_COLUMNS`` row per human trial (not 'sim'), in id order: its data quality, the
    rules recorded with it, and whether it counts, judged as the results judge it
    (``app.race.exclusion``)."""
    from app.race.exclusion import ExclusionRules, exclusion_reason, trial_failures
    from app.race.trial import OUTCOMES

    status = dict(conn.execute("SELECT id, status FROM participants").fetchall())
    withdrawn = {p for p, s in status.items() if s == "withdrawn"}
    out = []
    query = (
        "SELECT id, participant_id, plan_index, controller, practice, status, outcome, input_health "
        "FROM trials WHERE participant_id != 'sim' ORDER BY id"
    )
    for tid, person, index, controller, practice, state, outcome, health_text in conn.execute(query):
        health = json.loads(health_text) if health_text else None
        trial = {"participant_id": person, "status": state, "practice": practice, "outcome": outcome}
        failures = trial_failures({"input_health": health})
        reason = exclusion_reason(trial, withdrawn, failures, OUTCOMES)
        record = health if isinstance(health, dict) else {}
        connections = record.get("connections")
        out.append(
            {
                "trial_id": tid,
                "participant_id": person,
                "participant_status": status.get(person),
                "plan_index": index,
                "controller": controller,
                "practice": practice,
                "status": state,
                "ticks": record.get("ticks"),
                **{
                    f"{n}_share": record.get(f"{n}_share")
                    for n in ("stale", "late", "hidden", "unfocused", "unreported")
                },
                "connections": len(connections) if isinstance(connections, list) else None,
                "rules": ExclusionRules.recorded(record).model_dump() if record else None,
                "failed": [f.rule for f in failures],
                "excluded_by": reason,
                "counts": int(reason is None),
            }
        )
    return out


def write_quality(conn: sqlite3.Connection, fmt: str, handle: IO[str]) -> int:
    """Write ``trial_quality`` in ``fmt`` (CSV: JSON columns as JSON text); returns its rows."""
    rows = quality_rows(conn)
    if fmt == "csv":
        writer = csv.writer(handle, lineterminator="\r\n")
        writer.writerow(list(QUALITY_COLUMNS))
        for row in rows:
            cells = [json.dumps(v) if isinstance(v, (dict, list)) else v for v in row.values()]
            writer.writerow([csv_cell(v) for v in cells])
    else:
        json.dump(rows, handle, indent=None, allow_nan=False)
        handle.write("\n")
    return len(rows)


def data_dictionary() -> list[dict[str, str]]:
    """Every exported column with its meaning and unit: [{table, column, meaning}, ...]."""
    return (
        [
            {"table": table, "column": column, "meaning": meaning}
            for table in EXPORT_TABLES
            for column, meaning in COLUMNS[table].items()
            if column not in SECRET_COLUMNS.get(table, frozenset())
        ]
        + [{"table": QUALITY_TABLE, "column": c, "meaning": m} for c, m in QUALITY_COLUMNS.items()]
        + [{"table": "*", "column": "*", "meaning": CSV_TEXT_RULE}]
    )


def write_dictionary(fmt: str, handle: IO[str]) -> int:
    """Write the data dictionary in ``fmt`` to a text handle; returns its rows."""
    entries = data_dictionary()
    if fmt == "csv":
        writer = csv.DictWriter(handle, fieldnames=["table", "column", "meaning"], lineterminator="\r\n")
        writer.writeheader()
        writer.writerows({k: csv_cell(v) for k, v in entry.items()} for entry in entries)
    else:
        json.dump(entries, handle, indent=1)
        handle.write("\n")
    return len(entries)


def write_table(conn: sqlite3.Connection, table: str, fmt: str, handle: IO[str]) -> int:
    """Write one table in ``fmt`` ('csv' or 'json'); returns the rows written."""
    return write_csv(conn, table, handle) if check_format(fmt) == "csv" else write_json(conn, table, handle)


def _info(db: Path, summary: ExportSummary) -> str:
    return json.dumps(
        {"format": summary.format, "exported_at": utc_now(), "database": str(db), "rows": summary.rows},
        indent=1,
    )


def export_to_folder(db: Path, out: Path, *, fmt: str, tables: Sequence[str] | None = None) -> ExportSummary:
    """Write the export into the existing folder ``out`` (files of the same name are replaced)."""
    check_format(fmt)
    chosen = check_tables(tables)
    out = Path(out)
    if not out.is_dir():
        raise ExportError(f"output folder {out} does not exist")
    summary = ExportSummary(fmt)
    conn = _open(db)
    try:
        conn.execute("BEGIN")  # one snapshot of every table
        for table in chosen:
            name = f"{table}.{fmt}"
            with (out / name).open("w", newline="", encoding="utf-8") as handle:
                summary.rows[table] = write_table(conn, table, fmt, handle)
            summary.files.append(name)
        if "trials" in chosen:
            name = f"{QUALITY_TABLE}.{fmt}"
            with (out / name).open("w", newline="", encoding="utf-8") as handle:
                summary.rows[QUALITY_TABLE] = write_quality(conn, fmt, handle)
            summary.files.append(name)
    finally:
        conn.close()
    with (out / f"data_dictionary.{fmt}").open("w", newline="", encoding="utf-8") as handle:
        write_dictionary(fmt, handle)
    (out / "export_info.json").write_text(_info(db, summary) + "\n", encoding="utf-8")
    summary.files += [f"data_dictionary.{fmt}", "export_info.json"]
    return summary


def export_to_zip(
    db: Path, target: IO[bytes], *, fmt: str, tables: Sequence[str] | None = None
) -> ExportSummary:
    """Write the same files as ``export_to_folder`` into a zip archive on the binary handle ``target``."""
    check_format(fmt)
    chosen = check_tables(tables)
    summary = ExportSummary(fmt)
    conn = _open(db)
    try:
        with zipfile.ZipFile(target, "w", compression=zipfile.ZIP_DEFLATED) as archive:
            conn.execute("BEGIN")
            for table in chosen:
                name = f"{table}.{fmt}"
                with (
                    archive.open(name, "w") as raw,
                    io.TextIOWrapper(raw, encoding="utf-8", newline="") as handle,
                ):
                    summary.rows[table] = write_table(conn, table, fmt, handle)
                summary.files.append(name)
            if "trials" in chosen:
                name = f"{QUALITY_TABLE}.{fmt}"
                with (
                    archive.open(name, "w") as raw,
                    io.TextIOWrapper(raw, encoding="utf-8", newline="") as handle,
                ):
                    summary.rows[QUALITY_TABLE] = write_quality(conn, fmt, handle)
                summary.files.append(name)
            with (
                archive.open(f"data_dictionary.{fmt}", "w") as raw,
                io.TextIOWrapper(raw, encoding="utf-8", newline="") as handle,
            ):
                write_dictionary(fmt, handle)
            archive.writestr("export_info.json", _info(db, summary) + "\n")
    finally:
        conn.close()
    summary.files += [f"data_dictionary.{fmt}", "export_info.json"]
    return summary

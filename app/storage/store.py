"""The Store: every table's operations on one SQLite file in WAL mode, short-lived reader connections.

Every write goes through a queue to a single writer thread (``app.storage.writer``) that owns the
``sqlite_utils.Database``, runs each write in a ``BEGIN IMMEDIATE`` transaction and retries while
another process holds the lock. Telemetry (ticks, decisions, the input stream) is buffered there
and inserted at least every ``batch_rows`` rows or ``batch_s`` seconds, so a killed process loses
at most about ``batch_s`` of it; a finished trial (its remaining telemetry and its row) is
written in one transaction. Reads open their own connection, so they work from any thread while
the writer writes.

Write methods return at once. Those whose result the caller needs (a token, a trial id) wait for
the writer; the others return a ``concurrent.futures.Future``: ignore it, or call ``.result()``
to wait and see any error (failures are logged either way). Call ``flush()`` to read your own
telemetry writes.
"""

from __future__ import annotations

import atexit
import contextlib
import functools
import hashlib
import json
import logging
import re
import shutil
import sqlite3
import threading
import time
import weakref
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from concurrent.futures import Future
from concurrent.futures import TimeoutError as FutureTimeout
from datetime import UTC, datetime
from pathlib import Path
from typing import Any, TypeVar

from sqlite_utils import Database

from app.storage.schema import (
    DECISION_COLUMNS,
    INPUT_COLUMNS,
    JSON_COLUMNS,
    SECRET_COLUMNS,
    TICK_COLUMNS,
    migrate,
)
from app.storage.tokens import hash_token, hashes_match, new_token
from app.storage.writer import (
    FAULT_KINDS,
    MAX_PENDING_ROWS,
    STOP,
    Job,
    StoreBusy,
    StoreFault,
    Telemetry,
    Writer,
    check_writable,
    fault_kind,
    insert_rows,
)

log = logging.getLogger(__name__)

T = TypeVar("T")

SIM_PARTICIPANT = "sim"
"""Participant id that holds simulated studies; reserved, ``create_participant`` refuses it."""

BATCH_ROWS = 25
"""Telemetry rows of one trial and table buffered before they are inserted [-]."""

BATCH_S = 1.0
"""Longest time a telemetry row waits in the buffer before it is inserted [s]."""

EXPERIMENTER = "experimenter"
"""Name of the experimenter token in the ``credentials`` table."""

PARTICIPANT_FIELDS = frozenset(
    {"status", "notes", "input_source", "calibration", "consent", "plan_position", "pilot"}
)
"""Participant columns ``update_participant`` may change."""

PLAN_KEYS = frozenset(
    {
        "seed",
        "practice_count",
        "trials_per_controller",
        "first",
        "trials",
        "created_at",
        "design",
        "protocol_version",
    }
)
"""Keys a plan dict may carry (all optional: {} is an empty plan); ``first``: first measured
controller; ``design``: the realised order; ``protocol_version``: the protocol it was made from."""

PLAN_ENTRY_KEYS = frozenset({"index", "controller", "seed", "practice"})
"""Keys every entry of a plan's ``trials`` list must carry."""

_ID_CHARS = re.compile(r"[A-Za-z0-9_-]+")


class RegistrationRefused(ValueError):
    """A self-registration link's id belongs to a participant it did not register."""


class RegistrationFull(RegistrationRefused):
    """A self-registration link's study has as many participants as its cap."""


class TrialRunning(ValueError):
    """The participant already has a running trial; a second one is refused."""


class AlreadyAnswered(ValueError):
    """The participant already answered this questionnaire item on this occasion."""


def utc_now() -> str:
    """The current time as ISO-8601 UTC with milliseconds, e.g. 2026-05-09T07:35:25.123+00:00."""
    return datetime.now(UTC).isoformat(timespec="milliseconds")


def validate_participant_id(participant_id: str, *, allow_reserved: bool = False) -> str:
    """The id if it is 1-64 characters of [A-Za-z0-9_-] (and not 'sim' unless allowed); else ValueError."""
    if not isinstance(participant_id, str):
        raise ValueError(f"participant id must be a string, got {type(participant_id).__name__}")
    if not 1 <= len(participant_id) <= 64:
        raise ValueError(f"participant id must be 1-64 characters long, got {len(participant_id)}")
    if not _ID_CHARS.fullmatch(participant_id):
        bad = sorted({c for c in participant_id if not _ID_CHARS.fullmatch(c)})
        raise ValueError(
            f"participant id {participant_id!r} may contain only A-Z, a-z, 0-9, '_' and '-' (found {bad})"
        )
    if participant_id == SIM_PARTICIPANT and not allow_reserved:
        raise ValueError(f"participant id {SIM_PARTICIPANT!r} is reserved for simulated studies")
    return participant_id


def _plain(value: Any, *, keep_bool: bool = False) -> Any:
    """Python built-ins for storing: numpy scalars and arrays become floats, ints and lists.

    Booleans become 0/1 (SQLite has no bool) unless ``keep_bool`` (inside JSON).
    """
    if value is None or isinstance(value, str):
        return value
    if isinstance(value, bool):
        return value if keep_bool else int(value)
    if isinstance(value, int):
        return int(value)
    if isinstance(value, float):
        return float(value)
    if isinstance(value, Mapping):
        return {str(k): _plain(v, keep_bool=keep_bool) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(v, keep_bool=keep_bool) for v in value]
    tolist = getattr(value, "tolist", None)  # numpy scalars and arrays
    if callable(tolist):
        return _plain(tolist(), keep_bool=keep_bool)
    raise TypeError(f"cannot store a value of type {type(value).__name__}")


def _encode(table: str, row: Mapping[str, Any], *, json_now: bool = True) -> dict[str, Any]:
    """A row ready for SQLite: JSON columns as JSON text, every other value a plain scalar.

    ``json_now=False`` leaves the JSON columns' values as they are, for ``_encode_json`` later
    (on the writer thread: the trajectories of a decision are the costly part of encoding)."""
    json_columns = JSON_COLUMNS.get(table, frozenset())
    out: dict[str, Any] = {}
    for column, value in row.items():
        if column in json_columns:
            out[column] = _json_text(value) if json_now else value
            continue
        plain = _plain(value, keep_bool=False)
        if isinstance(plain, (list, dict)):
            raise ValueError(f"{table}.{column} holds a single value, got {type(value).__name__}")
        out[column] = plain
    return out


def _json_text(value: Any) -> str | None:
    plain = _plain(value, keep_bool=True)
    return None if plain is None else json.dumps(plain)


@functools.cache
def _json_encoder(table: str) -> Callable[[dict[str, Any]], None] | None:
    """What the writer thread does to a row of ``table`` queued with its JSON values unencoded."""
    columns = tuple(sorted(JSON_COLUMNS.get(table, ())))
    if not columns:
        return None

    def encode(row: dict[str, Any]) -> None:
        for column in columns:
            try:
                row[column] = _json_text(row[column])
            except (TypeError, ValueError):  # a bug: keep the row, say what could not be stored
                log.error("%s.%s: cannot store %r; stored NULL", table, column, type(row[column]).__name__)
                row[column] = None

    return encode


def _decode(table: str, row: sqlite3.Row) -> dict[str, Any]:
    """A stored row as a dict: JSON columns parsed, secret columns left out."""
    json_columns = JSON_COLUMNS.get(table, frozenset())
    secret = SECRET_COLUMNS.get(table, frozenset())
    out: dict[str, Any] = {}
    for column, value in zip(row.keys(), tuple(row), strict=True):
        if column in secret:
            continue
        out[column] = json.loads(value) if column in json_columns and value is not None else value
    return out


def _telemetry_rows(
    table: str,
    trial_id: int,
    rows: Iterable[Mapping[str, Any]],
    columns: tuple[str, ...],
    required: str | None = "step",
) -> list[dict[str, Any]]:
    """Rows with every column of ``table`` (missing ones NULL), checked and encoded but for the
    JSON columns, which the writer thread encodes (``_json_encoder``)."""
    allowed = frozenset(columns)
    out = []
    for row in rows:
        unknown = set(row) - allowed
        if unknown:
            raise ValueError(f"unknown {table} columns {sorted(unknown)}; known: {list(columns)}")
        if required is not None and row.get(required) is None:
            raise ValueError(f"every {table} row needs a {required!r}")
        full = {"trial_id": trial_id}
        full.update({c: row.get(c) for c in columns})
        out.append(_encode(table, full, json_now=False))
    return out


def _plan_row(participant_id: str, plan: Mapping[str, Any]) -> dict[str, Any]:
    """The ``plans`` row for a plan dict (see ``PLAN_KEYS``), checked."""
    unknown = set(plan) - PLAN_KEYS
    if unknown:
        raise ValueError(f"unknown plan keys {sorted(unknown)}; known: {sorted(PLAN_KEYS)}")
    trials = plan.get("trials", [])
    if not isinstance(trials, (list, tuple)):
        raise ValueError(f"plan 'trials' must be a list, got {type(trials).__name__}")
    for i, entry in enumerate(trials):
        if not isinstance(entry, Mapping) or not set(entry) >= PLAN_ENTRY_KEYS:
            raise ValueError(
                f"plan trial {i} must be a dict with keys {sorted(PLAN_ENTRY_KEYS)}, got {entry!r}"
            )
    return _encode(
        "plans",
        {
            "participant_id": participant_id,
            "seed": plan.get("seed"),
            "practice_count": plan.get("practice_count", 0),
            "trials_per_controller": plan.get("trials_per_controller", 0),
            "first": plan.get("first"),
            "trials": list(trials),
            "created_at": plan.get("created_at") or utc_now(),
            "design": plan.get("design"),
            "protocol_version": plan.get("protocol_version"),
        },
    )


def _insert_participant(
    db: Database,
    participant_id: str,
    plan_row: dict,
    *,
    notes: str,
    input_source: str,
    token_hash: str,
    pilot: bool = False,
    registered_via: str | None = None,
) -> None:
    """Insert a participant and its plan (inside a writer transaction); ValueError if it exists."""
    if db.execute("SELECT 1 FROM participants WHERE id = ?", [participant_id]).fetchone():
        raise ValueError(f"participant {participant_id!r} already exists")
    now = utc_now()
    db["participants"].insert(
        {
            "id": participant_id,
            "token_hash": token_hash,
            "status": "new",
            "notes": notes,
            "input_source": input_source,
            "consent": None,
            "calibration": None,
            "plan_position": 0,
            "created_at": now,
            "updated_at": now,
            "pilot": int(bool(pilot)),
            "registered_via": registered_via,
        }
    )
    db["plans"].insert(plan_row)


def _next_participant_number(db: Database) -> int:
    """Take the next participant number (0-based) from its counter, which never decreases."""
    row = db.execute("SELECT value FROM counters WHERE name = 'participant_number'").fetchone()
    db.execute("UPDATE counters SET value = value + 1 WHERE name = 'participant_number'")
    return int(row[0])


def _public_plan(row: sqlite3.Row) -> dict[str, Any]:
    """A plans row in the shape it was given: without its participant_id."""
    plan = _decode("plans", row)
    del plan["participant_id"]
    for key in ("design", "protocol_version"):  # the plans of migration 0007 name them
        if plan.get(key, 0) is None:
            del plan[key]
    return plan


def _count(db: Database, table: str, trial_id: int) -> int:
    return db.execute(f"SELECT count(*) FROM {table} WHERE trial_id = ?", [trial_id]).fetchone()[0]


_OPEN_STORES: weakref.WeakSet[Store] = weakref.WeakSet()


@atexit.register
def _close_open_stores() -> None:
    """At a normal interpreter exit, write what open Stores still have queued."""
    for store in list(_OPEN_STORES):
        store.close()


def _log_failure(future: Future) -> None:
    if future.cancelled():  # an API write given up while the database was locked (503)
        log.warning("store write %s not run: the database was busy", getattr(future, "job_name", "?"))
        return
    error = future.exception()
    if error is not None:
        log.error(
            "store write %s failed: %s: %s", getattr(future, "job_name", "?"), type(error).__name__, error
        )


class Store:
    """RaceLab's database: participants, plans, trials, ticks, decisions, studies (see ``schema.COLUMNS``).

    path: the SQLite file (created with its folder if missing). abort_running: mark trials left
    'running' by a previous process as 'aborted' (the server does; a study writer sharing the file
    with a running server must not). batch_rows, batch_s: telemetry batching [-], [s];
    max_pending_rows: telemetry held in memory at most while the database is locked [-].
    """

    def __init__(
        self,
        path: Path,
        *,
        abort_running: bool = True,
        batch_rows: int = BATCH_ROWS,
        batch_s: float = BATCH_S,
        max_pending_rows: int = MAX_PENDING_ROWS,
    ):
        self.path = Path(path)
        self._lock = threading.Lock()
        self._closed = False
        self._input_counts: dict[int, int] = {}  # input rows numbered so far, per trial [-]
        self._writer = Writer(
            self.path, batch_rows=batch_rows, batch_s=batch_s, max_pending_rows=max_pending_rows
        )
        self._writer.thread.start()
        try:
            # trials found 'running' at open and marked 'aborted' [-]
            self.aborted_at_start: int = self._call(lambda db: self._init(db, abort_running), "open")
        except BaseException:
            self.close()
            raise
        _OPEN_STORES.add(self)

    @staticmethod
    def _init(db: Database, abort_running: bool) -> int:
        applied = migrate(db)
        if applied:
            log.info("applied migrations %s", ", ".join(applied))
        if not abort_running:
            return 0
        with db.atomic():
            ids = [r[0] for r in db.execute("SELECT id FROM trials WHERE status = 'running' ORDER BY id")]
            for trial_id in ids:
                db.execute(
                    "UPDATE trials SET status = 'aborted', abort_reason = ?, steps = ?, decision_count = ? "
                    "WHERE id = ?",
                    [
                        "unfinished when the store was opened (the process ended mid-trial)",
                        _count(db, "ticks", trial_id),
                        _count(db, "decisions", trial_id),
                        trial_id,
                    ],
                )
        if ids:
            log.warning("marked %d unfinished trial(s) as aborted: %s", len(ids), ids)
        return len(ids)

    # ------------------------------------------------------------------ writer plumbing
    def _submit(
        self, fn: Callable[[Database], T], name: str, wait_s: float | None = None, *, checkpoint: bool = False
    ) -> Future[T]:
        """Queue ``fn(db)`` for the writer thread; its Future holds the result.

        wait_s: the job gives up (StoreBusy) if the write lock is not free within this [s].
        checkpoint: after the commit, truncate the WAL into the file (``Writer.checkpoint``).
        """
        future: Future[T] = Future()
        future.job_name = name  # type: ignore[attr-defined]
        deadline = time.monotonic() + wait_s if wait_s is not None else None
        with self._lock:
            if self._closed:
                raise RuntimeError(f"store {self.path} is closed")
            self._writer.put_job(Job(fn, future, name, deadline, checkpoint))
        return future

    def _fire(
        self, fn: Callable[[Database], T], name: str, wait_s: float | None = None, *, checkpoint: bool = False
    ) -> Future[T]:
        future = self._submit(fn, name, wait_s, checkpoint=checkpoint)
        future.add_done_callback(_log_failure)
        if wait_s is not None:
            self.wait(future, wait_s)
        return future

    def _call(self, fn: Callable[[Database], T], name: str, wait_s: float | None = None) -> T:
        future = self._submit(fn, name, wait_s)
        return self.wait(future, wait_s) if wait_s is not None else future.result()

    def wait(self, future: Future[T], wait_s: float) -> T:
        """The job's result within about ``wait_s`` [s]; StoreBusy (and the job cancelled) if it
        is still queued behind a write waiting for the lock, or the writer's StoreFault if it is
        queued behind one waiting for the disk."""
        try:
            return future.result(timeout=wait_s)
        except FutureTimeout:
            if future.cancel():
                fault = self._writer.fault()
                if fault is not None:  # queued behind a write that waits for the disk
                    raise fault from None
                raise StoreBusy(
                    f"the database is busy; {getattr(future, 'job_name', 'the write')} not written"
                ) from None
            return future.result()  # running: it ends by its own deadline

    def _put_telemetry(
        self, table: str, trial_id: int, rows: list[dict[str, Any]], *, json_unencoded: bool = True
    ) -> None:
        """Queue rows for the writer; ``json_unencoded``: their JSON columns still hold values,
        which the writer thread encodes (``_json_encoder``)."""
        with self._lock:
            if self._closed:
                raise RuntimeError(f"store {self.path} is closed")
            finish = _json_encoder(table) if json_unencoded else None
            self._writer.put_telemetry(Telemetry(table, trial_id, rows, finish))

    def fault(self) -> StoreFault | None:
        """Why the database takes no writes now (disk full, read-only, I/O error, file gone), or None."""
        return self._writer.fault()

    def free_bytes(self) -> int | None:
        """Free space on the database's disk for this process [bytes], None if it cannot be read."""
        try:
            return shutil.disk_usage(self.path.parent).free
        except OSError:
            return None

    def writer_stats(self) -> dict[str, Any]:
        """What the writer holds and did: ``writer.WriterStats`` as a dict (rows [-], seconds [s])."""
        return self._writer.snapshot()

    def flush(self, timeout: float | None = None) -> None:
        """Block until everything queued so far, buffered telemetry included, is written (timeout [s])."""
        self._submit(self._writer.flush_all, "flush").result(timeout)

    def close(self) -> None:
        """Write everything queued, stop the writer thread and close the file. Safe to call twice."""
        with self._lock:
            if self._closed:
                return
            self._closed = True
            self._writer.stopping.set()
            self._writer.queue.put(STOP)
        self._writer.thread.join()

    def __enter__(self) -> Store:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # ------------------------------------------------------------------ reads
    @contextlib.contextmanager
    def _reader(self) -> Iterator[sqlite3.Connection]:
        # mode=rw: a deleted file is an error here, never a new empty database at the path; and no
        # reader while the file is read-only (a reader writes into the -shm mapping: SIGBUS)
        check_writable(self.path)
        try:
            conn = sqlite3.connect(f"{self.path.resolve().as_uri()}?mode=rw", uri=True, timeout=10.0)
        except sqlite3.OperationalError as error:
            kind = fault_kind(error) or "gone"
            raise StoreFault(kind, f"{FAULT_KINDS[kind]} (cannot read {self.path}: {error})") from None
        try:
            conn.row_factory = sqlite3.Row
            conn.execute("PRAGMA query_only = ON")
            yield conn
        finally:
            conn.close()

    def _rows(self, table: str, sql: str, params: Iterable[Any] = ()) -> list[dict[str, Any]]:
        with self._reader() as conn:
            return [_decode(table, row) for row in conn.execute(sql, list(params))]

    def _one(self, table: str, sql: str, params: Iterable[Any] = ()) -> dict[str, Any] | None:
        rows = self._rows(table, sql, params)
        return rows[0] if rows else None

    # ------------------------------------------------------------------ tokens
    def ensure_experimenter_token(self) -> str | None:
        """On the first start, a new experimenter token (stored only hashed; print it once); later None."""
        token = new_token()

        def job(db: Database) -> str | None:
            cursor = db.execute(
                "INSERT OR IGNORE INTO credentials (name, token_hash, created_at) VALUES (?, ?, ?)",
                [EXPERIMENTER, hash_token(token), utc_now()],
            )
            return token if cursor.rowcount == 1 else None

        created = self._call(job, "ensure_experimenter_token")
        if created is not None:
            log.info("created the experimenter token")
        return created

    def reset_experimenter_token(self) -> str:
        """Replace the experimenter token with a new one and return it (the old one stops working)."""
        token = new_token()
        self._call(
            lambda db: db.execute(
                "INSERT OR REPLACE INTO credentials (name, token_hash, created_at) VALUES (?, ?, ?)",
                [EXPERIMENTER, hash_token(token), utc_now()],
            ),
            "reset_experimenter_token",
        )
        log.info("reset the experimenter token")
        return token

    def check_experimenter_token(self, token: str) -> bool:
        """Whether ``token`` is the experimenter token (constant-time comparison of hashes)."""
        with self._reader() as conn:
            row = conn.execute("SELECT token_hash FROM credentials WHERE name = ?", [EXPERIMENTER]).fetchone()
        return hashes_match(row["token_hash"] if row else None, token)

    # ------------------------------------------------------------------ participants and plans
    def create_participant(
        self,
        participant_id: str,
        *,
        plan: Mapping[str, Any] | Callable[[int], Mapping[str, Any]],
        notes: str = "",
        input_source: str = "browser",
        pilot: bool = False,
        wait_s: float | None = None,
    ) -> str:
        """Create a participant (status 'new') with its plan (keys ``PLAN_KEYS``); returns its new token.

        plan: the plan, or a function of the participant's number (participants ever created before
        it, deleted ones included, 'sim' not counted: ``counters.participant_number``) that makes
        it, called in the same transaction as the insert, so participants created at the same time
        get distinct numbers and a deletion never hands a plan out twice. wait_s: StoreBusy if the
        write lock is not free within this [s]. ValueError for an invalid, reserved or existing id
        or a malformed plan.
        """
        validate_participant_id(participant_id)
        fixed_row = None if callable(plan) else _plan_row(participant_id, plan)
        token = new_token()

        def job(db: Database) -> None:
            with db.atomic():
                plan_row = fixed_row
                number = _next_participant_number(db)
                if plan_row is None:
                    plan_row = _plan_row(participant_id, plan(number))
                _insert_participant(
                    db,
                    participant_id,
                    plan_row,
                    notes=str(notes),
                    input_source=str(input_source),
                    token_hash=hash_token(token),
                    pilot=pilot,
                )

        self._call(job, "create_participant", wait_s)
        log.info("created participant %s", participant_id)
        return token

    def register_participant(
        self,
        participant_id: str,
        *,
        study_code: str,
        cap: int,
        plan: Callable[[int], Mapping[str, Any]],
        wait_s: float | None = None,
    ) -> tuple[str, bool]:
        """A page session credential for the participant of a self-registration link
        (``/join/STUDY_CODE?pid=ID``), made on their first visit; returns (credential, created).

        The same id again resumes the same participant (a new credential, never a second
        participant). RegistrationRefused when the id belongs to a participant the link did not
        make, or when ``cap`` participants registered by this study code exist already. plan: as
        ``create_participant``'s, called in the insert's transaction.
        """
        validate_participant_id(participant_id)
        credential = new_token()

        def job(db: Database) -> bool:
            with db.atomic():
                row = db.execute(
                    "SELECT registered_via FROM participants WHERE id = ?", [participant_id]
                ).fetchone()
                created = row is None
                if row is not None and row[0] != study_code:
                    raise RegistrationRefused(
                        f"the id {participant_id!r} is taken by a participant this link did not register"
                    )
                if created:
                    made = db.execute(
                        "SELECT count(*) FROM participants WHERE registered_via = ?", [study_code]
                    ).fetchone()[0]
                    if made >= cap:
                        raise RegistrationFull(f"this study is full: all {cap} places are taken")
                    number = _next_participant_number(db)
                    _insert_participant(
                        db,
                        participant_id,
                        _plan_row(participant_id, plan(number)),
                        notes="",
                        input_source="browser",
                        token_hash=hash_token(new_token()),  # never shown: the link is the way in
                        registered_via=study_code,
                    )
                db.execute(
                    "INSERT INTO page_sessions (token_hash, participant_id, created_at) VALUES (?, ?, ?)",
                    [hash_token(credential), participant_id, utc_now()],
                )
                return created

        created = self._call(job, "register_participant", wait_s)
        if created:
            log.info("participant %s registered by study code %s", participant_id, study_code)
        return credential, created

    # ------------------------------------------------------------------ protocols
    def store_protocol(
        self, *, name: str, source: str, text: str, wait_s: float | None = None
    ) -> dict[str, Any]:
        """The stored protocol version of this canonical ``text``: the existing one with its SHA-256,
        else a new version (the previous versions stay as they are: a change is never an edit)."""
        digest = hashlib.sha256(text.encode("utf-8")).hexdigest()

        def job(db: Database) -> int:
            with db.atomic():
                row = db.execute(
                    "SELECT version FROM protocols WHERE sha256 = ? ORDER BY version LIMIT 1", [digest]
                ).fetchone()
                if row is not None:
                    return int(row[0])
                last = db.execute("SELECT coalesce(max(version), 0) FROM protocols").fetchone()[0]
                db["protocols"].insert(
                    {
                        "version": last + 1,
                        "name": name,
                        "source": source,
                        "text": text,
                        "sha256": digest,
                        "created_at": utc_now(),
                        "frozen_at": None,
                    }
                )
                return last + 1

        version = self._call(job, "store_protocol", wait_s)
        stored = self.protocol(version)
        assert stored is not None
        return stored

    def protocol(self, version: int) -> dict[str, Any] | None:
        """One protocol version (version, name, source, text, sha256, created_at, frozen_at), or None."""
        return self._one("protocols", "SELECT * FROM protocols WHERE version = ?", [version])

    def protocols(self) -> list[dict[str, Any]]:
        """Every protocol version, oldest first."""
        return self._rows("protocols", "SELECT * FROM protocols ORDER BY version")

    # ------------------------------------------------------------------ instruction screens
    def instruction_views(self, participant_id: str) -> list[dict[str, Any]]:
        """The instruction screens the participant was shown (screen, protocol_version, shown_at,
        continued_at), in the order first shown."""
        return self._rows(
            "instruction_views",
            "SELECT * FROM instruction_views WHERE participant_id = ? ORDER BY shown_at, screen",
            [participant_id],
        )

    def instruction_shown(
        self, participant_id: str, screen: str, protocol_version: int | None, *, continued: bool = False
    ) -> Future[None]:
        """Note that ``screen`` was shown (the first time counts) or, ``continued``, that the
        participant pressed Continue on it (the first press counts)."""
        now = utc_now()

        def job(db: Database) -> None:
            with db.atomic():
                db.execute(
                    "INSERT OR IGNORE INTO instruction_views (participant_id, screen, protocol_version, "
                    "shown_at) VALUES (?, ?, ?, ?)",
                    [participant_id, screen, protocol_version, now],
                )
                if continued:
                    db.execute(
                        "UPDATE instruction_views SET continued_at = ? WHERE participant_id = ? AND screen = ? "
                        "AND continued_at IS NULL",
                        [now, participant_id, screen],
                    )

        return self._fire(job, "instruction_shown")

    def reset_participant_token(self, participant_id: str, *, wait_s: float | None = None) -> str:
        """A new token for ``participant_id`` (the old one, and its join link, stop working).

        KeyError if there is no such participant; StoreBusy if the lock is not free within wait_s [s].
        """
        token = new_token()

        def job(db: Database) -> None:
            with db.atomic():
                cursor = db.execute(
                    "UPDATE participants SET token_hash = ? WHERE id = ?", [hash_token(token), participant_id]
                )
                if cursor.rowcount != 1:
                    raise KeyError(f"no participant {participant_id!r}")
                # the old link's pages lose their credentials with it
                db.execute("DELETE FROM page_sessions WHERE participant_id = ?", [participant_id])

        self._call(job, "reset_participant_token", wait_s)
        log.info("new token for participant %s", participant_id)
        return token

    def ensure_sim_participant(self) -> None:
        """Create participant 'sim' (empty plan) unless it exists."""

        def job(db: Database) -> None:
            with db.atomic():
                if not db.execute("SELECT 1 FROM participants WHERE id = ?", [SIM_PARTICIPANT]).fetchone():
                    row = _plan_row(SIM_PARTICIPANT, {})
                    _insert_participant(
                        db,
                        SIM_PARTICIPANT,
                        row,
                        notes="simulated studies",
                        input_source="simulated",
                        token_hash=hash_token(new_token()),
                    )

        self._call(job, "ensure_sim_participant")

    def _participants(self, where: str = "", params: Iterable[Any] = ()) -> list[dict[str, Any]]:
        with self._reader() as conn:
            rows = conn.execute(f"SELECT * FROM participants {where} ORDER BY created_at, id", list(params))
            people = [_decode("participants", row) for row in rows]
            if len(people) == 1:
                plan_rows = conn.execute("SELECT * FROM plans WHERE participant_id = ?", [people[0]["id"]])
            else:
                plan_rows = conn.execute("SELECT * FROM plans") if people else []
            plans = {row["participant_id"]: _public_plan(row) for row in plan_rows}
        for person in people:
            person["plan"] = plans.get(person["id"])
            person["pilot"] = bool(person.get("pilot"))
        return people

    def participant_for_token(self, token: str) -> dict[str, Any] | None:
        """The participant (as ``get_participant``) whose join token or page session credential
        (``open_page_session``) this is, or None.

        Looked up by the token's hash and compared in constant time.
        """
        if not isinstance(token, str):
            return None
        presented = hash_token(token)
        with self._reader() as conn:
            row = conn.execute(
                "SELECT id, token_hash FROM participants WHERE token_hash = ?", [presented]
            ).fetchone()
            if row is None:
                row = conn.execute(
                    "SELECT participant_id AS id, token_hash FROM page_sessions WHERE token_hash = ?",
                    [presented],
                ).fetchone()
        if row is None or not hashes_match(row["token_hash"], token):
            return None
        return self.get_participant(row["id"])

    def open_page_session(self, participant_id: str, *, wait_s: float | None = None) -> str:
        """A new page session credential for the participant (the page trades its join link's token
        for it, so the token leaves the address bar); it authenticates as the join token does until
        the participant is deleted or their token is reset. StoreBusy / StoreFault past ``wait_s``."""
        credential = new_token()

        def job(db: Database) -> None:
            db.execute(
                "INSERT INTO page_sessions (token_hash, participant_id, created_at) VALUES (?, ?, ?)",
                [hash_token(credential), participant_id, utc_now()],
            )

        self._call(job, "open_page_session", wait_s)
        return credential

    def get_participant(self, participant_id: str) -> dict[str, Any] | None:
        """The participant's row (JSON parsed, no token hash) with its ``plan`` (as get_plan), or None."""
        people = self._participants("WHERE id = ?", [participant_id])
        return people[0] if people else None

    def list_participants(self) -> list[dict[str, Any]]:
        """Every participant (as ``get_participant``), oldest first."""
        return self._participants()

    def update_participant(
        self, participant_id: str, *, wait_s: float | None = None, **fields: Any
    ) -> Future[None]:
        """Change status, notes, input_source, calibration (JSON), consent (JSON) or plan_position [-].

        ValueError at once for unknown fields; the Future fails with KeyError for an unknown id.
        wait_s: wait for the write, StoreBusy if the lock is not free within this [s].
        """
        unknown = set(fields) - PARTICIPANT_FIELDS
        if unknown:
            raise ValueError(
                f"cannot update participant fields {sorted(unknown)}; allowed: {sorted(PARTICIPANT_FIELDS)}"
            )
        position = fields.get("plan_position", 0)
        if isinstance(position, bool) or not isinstance(position, int) or position < 0:
            raise ValueError(f"plan_position must be an int >= 0, got {position!r}")
        for name in ("status", "notes", "input_source"):
            if name in fields and not isinstance(fields[name], str):
                raise ValueError(f"{name} must be a string, got {type(fields[name]).__name__}")
        values = _encode("participants", fields)
        values["updated_at"] = utc_now()

        def job(db: Database) -> None:
            assignments = ", ".join(f"{column} = ?" for column in values)
            with db.atomic():
                cursor = db.execute(
                    f"UPDATE participants SET {assignments} WHERE id = ?", [*values.values(), participant_id]
                )
                if cursor.rowcount != 1:
                    raise KeyError(f"no participant {participant_id!r}")

        return self._fire(job, "update_participant", wait_s)

    def delete_participant(self, participant_id: str, *, wait_s: float | None = None) -> Future[bool]:
        """Delete a participant with its plan, trials, ticks, decisions, inputs and answers in one
        transaction, overwritten with zeros (``secure_delete``) and the WAL truncated after it (see
        ``erase_participant_data``, which keeps a tombstone instead).

        Deleting 'sim' also deletes every study. The Future holds whether the participant existed.
        wait_s: wait for the write, StoreBusy if the lock is not free within this [s].
        """
        validate_participant_id(participant_id, allow_reserved=True)

        def job(db: Database) -> bool:
            with db.atomic():
                if not db.execute("SELECT 1 FROM participants WHERE id = ?", [participant_id]).fetchone():
                    return False
                trial_ids = [
                    r[0]
                    for r in db.execute("SELECT id FROM trials WHERE participant_id = ?", [participant_id])
                ]
                _delete_race_rows(db, participant_id)
                db.execute("DELETE FROM page_sessions WHERE participant_id = ?", [participant_id])
                db.execute("DELETE FROM answers WHERE participant_id = ?", [participant_id])
                db.execute("DELETE FROM instruction_views WHERE participant_id = ?", [participant_id])
                db.execute("DELETE FROM trials WHERE participant_id = ?", [participant_id])
                db.execute("DELETE FROM plans WHERE participant_id = ?", [participant_id])
                db.execute("DELETE FROM participants WHERE id = ?", [participant_id])
                if participant_id == SIM_PARTICIPANT:
                    db.execute("DELETE FROM studies")
            self._writer.drop(trial_ids)
            log.info("deleted participant %s and %d trial(s)", participant_id, len(trial_ids))
            return True

        return self._fire(job, "delete_participant", wait_s, checkpoint=True)

    def erase_participant_data(
        self, participant_id: str, *, wait_s: float | None = None
    ) -> Future[dict[str, int] | None]:
        """Erase a participant's data and keep a tombstone, in one transaction through the writer.

        Deleted: their trials with every tick, decision and input row, their questionnaire answers
        and page sessions; their
        row keeps only id, status 'deleted', input source, plan position, created_at and a new
        token hash (the join link stops working): notes, consent and calibration are emptied. The
        plan stays (seed, order, first controller: the counterbalancing, no personal data). Freed
        pages are overwritten with zeros (the writer's ``secure_delete``) and the WAL is truncated
        after the commit, so nothing of it is left in the .db or -wal file. The Future holds the
        rows deleted per table ({trials, ticks, decisions, inputs, trial_chasers, page_sessions, answers} [-]), or None
        for an unknown participant. ValueError for 'sim' (its studies go with ``delete_participant``).
        wait_s: wait for the write, StoreBusy if the lock is not free within this [s].
        """
        validate_participant_id(participant_id)
        token_hash = hash_token(new_token())

        def job(db: Database) -> dict[str, int] | None:
            with db.atomic():
                if not db.execute("SELECT 1 FROM participants WHERE id = ?", [participant_id]).fetchone():
                    return None
                trial_ids = [
                    r[0]
                    for r in db.execute("SELECT id FROM trials WHERE participant_id = ?", [participant_id])
                ]
                deleted = _delete_race_rows(db, participant_id)
                for table in ("page_sessions", "answers", "trials"):
                    deleted[table] = db.execute(
                        f"DELETE FROM {table} WHERE participant_id = ?", [participant_id]
                    ).rowcount
                db.execute(
                    "UPDATE participants SET status = 'deleted', notes = '', consent = NULL, "
                    "calibration = NULL, token_hash = ?, updated_at = ? WHERE id = ?",
                    [token_hash, utc_now(), participant_id],
                )
            self._writer.drop(trial_ids)
            log.info(
                "erased the data of participant %s (%d trial(s)); kept its tombstone",
                participant_id,
                len(trial_ids),
            )
            return deleted

        return self._fire(job, "erase_participant_data", wait_s, checkpoint=True)

    def get_plan(self, participant_id: str) -> dict[str, Any] | None:
        """The plan: seed, practice_count, trials_per_controller, first, trials, created_at; or None."""
        with self._reader() as conn:
            row = conn.execute("SELECT * FROM plans WHERE participant_id = ?", [participant_id]).fetchone()
        return _public_plan(row) if row is not None else None

    # ------------------------------------------------------------------ trials
    def start_trial(
        self,
        *,
        participant_id: str,
        plan_index: int | None,
        practice: bool,
        controller: str,
        opponent_kind: str,
        seed: int,
        settings: Mapping[str, Any],
        code_version: str,
        input_source: str,
        chasers: Sequence[Mapping[str, Any]] = (),
        wait_s: float | None = None,
    ) -> int:
        """Store a new trial with status 'running' and return its id (waits for the writer).

        chasers: a race of several chasers: each chaser's ``trial_chasers`` row in start order
        ({kind, participant_id}; numbered from 1), stored in the same transaction. KeyError for an
        unknown participant; TrialRunning if the participant has a running trial (one trial at a
        time per participant, decided in the same transaction). wait_s: StoreBusy or StoreFault
        when it cannot be written within this [s].
        """
        row = _encode(
            "trials",
            {
                "participant_id": participant_id,
                "plan_index": plan_index,
                "practice": bool(practice),
                "controller": controller,
                "opponent_kind": opponent_kind,
                "seed": seed,
                "settings": settings,
                "code_version": code_version,
                "input_source": input_source,
                "status": "running",
                "started_at": utc_now(),
            },
        )

        def job(db: Database) -> int:
            with db.atomic():
                if not db.execute("SELECT 1 FROM participants WHERE id = ?", [participant_id]).fetchone():
                    raise KeyError(f"no participant {participant_id!r}")
                running = db.execute(
                    "SELECT id FROM trials WHERE participant_id = ? AND status = 'running'", [participant_id]
                ).fetchone()
                if running is not None and participant_id != SIM_PARTICIPANT:
                    raise TrialRunning(f"participant {participant_id!r} already races trial {running[0]}")
                # the first trial under a protocol freezes it (the plan names its version)
                db.execute(
                    "UPDATE protocols SET frozen_at = ? WHERE frozen_at IS NULL AND version = "
                    "(SELECT protocol_version FROM plans WHERE participant_id = ?)",
                    [row["started_at"], participant_id],
                )
                trial_id = int(db["trials"].insert(row).last_pk)
                if chasers:
                    db["trial_chasers"].insert_all(
                        {
                            "trial_id": trial_id,
                            "chaser": number,
                            "kind": chaser["kind"],
                            "participant_id": chaser.get("participant_id"),
                        }
                        for number, chaser in enumerate(chasers, start=1)
                    )
                return trial_id

        trial_id = self._call(job, "start_trial", wait_s)
        log.info(
            "started trial %d (participant %s, %s vs %s)", trial_id, participant_id, controller, opponent_kind
        )
        return trial_id

    def add_ticks(self, trial_id: int, rows: Iterable[Mapping[str, Any]]) -> None:
        """Queue tick rows (columns ``schema.TICK_COLUMNS``; missing ones NULL); written in batches.

        ValueError at once for unknown columns or a row without 'step'.
        """
        encoded = _telemetry_rows("ticks", trial_id, rows, TICK_COLUMNS)
        if encoded:
            self._put_telemetry("ticks", trial_id, encoded)

    def add_decisions(self, trial_id: int, rows: Iterable[Mapping[str, Any]]) -> None:
        """Queue decision rows (columns ``schema.DECISION_COLUMNS``); written in batches."""
        encoded = _telemetry_rows("decisions", trial_id, rows, DECISION_COLUMNS)
        if encoded:
            self._put_telemetry("decisions", trial_id, encoded)

    def add_inputs(self, trial_id: int, rows: Iterable[Mapping[str, Any]]) -> None:
        """Queue input-stream rows (columns ``schema.INPUT_COLUMNS``), numbered ``n`` in this order.

        Written in batches, like ticks. ValueError at once for unknown columns.
        """
        encoded = _telemetry_rows("inputs", trial_id, rows, INPUT_COLUMNS, required="seq")
        if not encoded:
            return
        with self._lock:
            first = self._input_counts.get(trial_id, 0)
            self._input_counts[trial_id] = first + len(encoded)
        for n, row in enumerate(encoded, start=first):
            row["n"] = n
        self._put_telemetry("inputs", trial_id, encoded)

    def add_input(
        self,
        trial_id: int,
        *,
        participant_id: str,
        phase: str,
        seq: int,
        t_client: float,
        received_unix_s: float,
        steering: float,
        throttle: float,
        brake: float,
        raw: Mapping[str, Any] | None,
        connection: int | None = None,
    ) -> None:
        """Queue one input-stream row (a message the socket validated), numbered ``n`` in order.

        The fast path of ``add_inputs`` for the 60 Hz stream: t_client [ms], received_unix_s [s
        since the epoch, UTC], steering, throttle, brake [-]; raw: the device values or None;
        connection: the page connection that sent it [-], None for a server-host wheel.
        """
        with self._lock:
            n = self._input_counts.get(trial_id, 0)
            self._input_counts[trial_id] = n + 1
        row = {
            "trial_id": trial_id,
            "n": n,
            "participant_id": participant_id,
            "phase": phase,
            "seq": int(seq),
            "t_client": float(t_client),
            "received_unix_s": float(received_unix_s),
            "steering": float(steering),
            "throttle": float(throttle),
            "brake": float(brake),
            "raw": raw,  # encoded on the writer thread
            "connection": connection,
        }
        self._put_telemetry("inputs", trial_id, [row])

    def finish_trial(
        self,
        trial_id: int,
        *,
        outcome: str,
        time_s: float,
        final_gap: float,
        lateness: Mapping[str, float] | None,
        input_health: Mapping[str, Any] | None,
        mpc: Mapping[str, Any] | None,
        ticks: Iterable[Mapping[str, Any]] = (),
        decisions: Iterable[Mapping[str, Any]] = (),
        steps: int | None = None,
        decision_mean_s: float | None = None,
        decision_max_s: float | None = None,
        wall_s: float | None = None,
        invalid_reason: str | None = None,
        wall_contact_ticks: int | None = None,
        chasers: Sequence[Mapping[str, Any]] = (),
    ) -> Future[None]:
        """Write the trial's remaining telemetry and its result in ONE transaction (status 'finished',
        or 'invalid' with ``invalid_reason`` in ``abort_reason``: raced to its end but not to count).

        time_s: race time of the outcome [s]; final_gap [m]; lateness: {p50, p99, max} of the step
        clock [s]; steps defaults to the number of stored ticks; wall_contact_ticks: steps in which
        the opponent touched a wall [-]; chasers: a race of several chasers: each chaser's outcome,
        passed_s [s], final_gap [m], braked [-] and (a participant's) dropped_s [s] and stale_ticks [-] in
        start order (its ``trial_chasers`` row, stored by
        ``start_trial``, updated in the same transaction). The Future fails (and nothing is
        written) if the trial is not running or a row is rejected.
        """
        lateness = dict(lateness) if lateness is not None else {}
        missing = {"p50", "p99", "max"} - set(lateness) if lateness else set()
        if missing:
            raise ValueError(f"lateness needs keys p50, p99 and max [s]; missing {sorted(missing)}")
        tick_rows = _telemetry_rows("ticks", trial_id, ticks, TICK_COLUMNS)
        decision_rows = _telemetry_rows("decisions", trial_id, decisions, DECISION_COLUMNS)
        for table, rows in (("ticks", tick_rows), ("decisions", decision_rows)):
            encode = _json_encoder(table)
            if encode is not None:
                for row in rows:
                    encode(row)
        values = _encode(
            "trials",
            {
                "status": "finished" if invalid_reason is None else "invalid",
                "abort_reason": invalid_reason,
                "outcome": outcome,
                "time_s": time_s,
                "final_gap": final_gap,
                "lateness_p50_s": lateness.get("p50"),
                "lateness_p99_s": lateness.get("p99"),
                "lateness_max_s": lateness.get("max"),
                "input_health": input_health,
                "mpc": mpc,
                "decision_mean_s": decision_mean_s,
                "decision_max_s": decision_max_s,
                "wall_s": wall_s,
                "wall_contact_ticks": wall_contact_ticks,
            },
        )

        def job(db: Database) -> None:
            buffered_ticks = self._writer.take("ticks", trial_id)
            buffered_decisions = self._writer.take("decisions", trial_id)
            buffered_inputs = self._writer.take("inputs", trial_id)
            try:
                with db.atomic():
                    row = db.execute("SELECT status FROM trials WHERE id = ?", [trial_id]).fetchone()
                    if row is None:
                        raise KeyError(f"no trial {trial_id}")
                    if row[0] != "running":
                        raise ValueError(f"trial {trial_id} is {row[0]}, not running")
                    if buffered_ticks or tick_rows:
                        insert_rows(db, "ticks", buffered_ticks + tick_rows)
                    if buffered_decisions or decision_rows:
                        insert_rows(db, "decisions", buffered_decisions + decision_rows)
                    if buffered_inputs:
                        insert_rows(db, "inputs", buffered_inputs)
                    for number, chaser in enumerate(chasers, start=1):
                        db.execute(
                            "UPDATE trial_chasers SET outcome = ?, passed_s = ?, final_gap = ?, braked = ?, "
                            "dropped_s = ?, stale_ticks = ? WHERE trial_id = ? AND chaser = ?",
                            [
                                chaser["outcome"],
                                chaser["passed_s"],
                                chaser["final_gap"],
                                chaser["braked"],
                                chaser.get("dropped_s"),
                                chaser.get("stale_ticks"),
                                trial_id,
                                number,
                            ],
                        )
                    db["trials"].update(
                        trial_id,
                        {
                            **values,
                            "steps": steps if steps is not None else _count(db, "ticks", trial_id),
                            "decision_count": _count(db, "decisions", trial_id),
                            "finished_at": utc_now(),
                        },
                    )
            except BaseException:
                self._writer.put_back("ticks", trial_id, buffered_ticks)
                self._writer.put_back("decisions", trial_id, buffered_decisions)
                self._writer.put_back("inputs", trial_id, buffered_inputs)
                raise
            self._writer.taken_written(len(buffered_ticks) + len(buffered_decisions) + len(buffered_inputs))
            log.info("finished trial %d: %s at %.1f s", trial_id, outcome, time_s)

        return self._fire(job, "finish_trial")

    def abort_trial(self, trial_id: int, reason: str) -> Future[bool]:
        """Write the trial's buffered telemetry and mark it 'aborted' with ``reason``.

        The Future holds False (and logs) if the trial was not running.
        """

        def job(db: Database) -> bool:
            self._writer.flush_trial(db, trial_id)
            with db.atomic():
                cursor = db.execute(
                    "UPDATE trials SET status = 'aborted', abort_reason = ?, finished_at = ?, steps = ?, "
                    "decision_count = ? WHERE id = ? AND status = 'running'",
                    [
                        reason,
                        utc_now(),
                        _count(db, "ticks", trial_id),
                        _count(db, "decisions", trial_id),
                        trial_id,
                    ],
                )
            if cursor.rowcount != 1:
                log.warning("abort_trial(%d): the trial is not running", trial_id)
                return False
            log.info("aborted trial %d: %s", trial_id, reason)
            return True

        return self._fire(job, "abort_trial")

    def get_trial(self, trial_id: int) -> dict[str, Any] | None:
        """The trial's row (JSON columns parsed), or None."""
        return self._one("trials", "SELECT * FROM trials WHERE id = ?", [trial_id])

    def list_trials(
        self, participant_id: str | None = None, status: str | None = None, *, study_id: int | None = None
    ) -> list[dict[str, Any]]:
        """Trials in id order, optionally only one participant's, one status or one study's."""
        where, params = [], []
        for column, value in (("participant_id", participant_id), ("status", status), ("study_id", study_id)):
            if value is not None:
                where.append(f"{column} = ?")
                params.append(value)
        clause = f" WHERE {' AND '.join(where)}" if where else ""
        return self._rows("trials", f"SELECT * FROM trials{clause} ORDER BY id", params)

    def tick_positions(self, trial_ids: Iterable[int]) -> dict[int, list[dict[str, Any]]]:
        """``read_tick_positions`` through the store's reader."""
        with self._reader() as conn:
            return read_tick_positions(conn, trial_ids)

    def last_trial(self, participant_id: str) -> dict[str, Any] | None:
        """The participant's newest trial (JSON columns parsed), or None."""
        return self._one(
            "trials",
            "SELECT * FROM trials WHERE participant_id = ? ORDER BY id DESC LIMIT 1",
            [participant_id],
        )

    def ticks(self, trial_id: int) -> list[dict[str, Any]]:
        """The trial's stored tick rows in step order."""
        return self._rows("ticks", "SELECT * FROM ticks WHERE trial_id = ? ORDER BY step", [trial_id])

    def inputs(self, trial_id: int) -> list[dict[str, Any]]:
        """The trial's stored input stream in order of arrival (``raw`` parsed)."""
        return self._rows("inputs", "SELECT * FROM inputs WHERE trial_id = ? ORDER BY n", [trial_id])

    def trial_chasers(self, trial_id: int) -> list[dict[str, Any]]:
        """The chasers of a race of several, in start order (empty for a two-robot trial)."""
        return self._rows(
            "trial_chasers", "SELECT * FROM trial_chasers WHERE trial_id = ? ORDER BY chaser", [trial_id]
        )

    def decisions(self, trial_id: int) -> list[dict[str, Any]]:
        """The trial's stored decision rows in step order (JSON columns parsed)."""
        return self._rows("decisions", "SELECT * FROM decisions WHERE trial_id = ? ORDER BY step", [trial_id])

    def list_studies(self) -> list[dict[str, Any]]:
        """Every simulated study (config parsed), oldest first."""
        return self._rows("studies", "SELECT * FROM studies ORDER BY id")

    def get_study(self, study_id: int) -> dict[str, Any] | None:
        """One simulated study, or None."""
        return self._one("studies", "SELECT * FROM studies WHERE id = ?", [study_id])

    # ------------------------------------------------------------------ questionnaires
    def register_questionnaires(self, definitions: Iterable[Mapping[str, Any]]) -> None:
        """Store each questionnaire definition ({sha256, questionnaire_id, definition, source}) once;
        a definition already stored (same SHA-256) keeps its first row. Waits for the writer."""
        rows = [
            _encode("questionnaires", {**d, "first_loaded_at": utc_now()}, json_now=True) for d in definitions
        ]

        def job(db: Database) -> None:
            with db.atomic():
                for row in rows:
                    db["questionnaires"].insert(row, ignore=True)

        if rows:
            self._call(job, "register_questionnaires")

    def answered_items(self, participant_id: str, after_index: int) -> set[tuple[str, str]]:
        """(questionnaire_id, item_id) of every answer the participant gave after plan item ``after_index``."""
        with self._reader() as conn:
            rows = conn.execute(
                "SELECT questionnaire_id, item_id FROM answers WHERE participant_id = ? AND after_index = ?",
                [participant_id, after_index],
            ).fetchall()
        return {(r[0], r[1]) for r in rows}

    def questionnaire_opened_at(self, participant_id: str, after_index: int) -> str | None:
        """When the questionnaires after plan item ``after_index`` could first be shown again: the
        later of that item's finished trial and the participant's last answer there (ISO-8601 UTC)."""
        with self._reader() as conn:
            row = conn.execute(
                "SELECT max(at) FROM (SELECT max(finished_at) AS at FROM trials WHERE participant_id = ? "
                "AND plan_index = ? AND status = 'finished' UNION ALL SELECT max(answered_at) FROM answers "
                "WHERE participant_id = ? AND after_index = ?)",
                [participant_id, after_index, participant_id, after_index],
            ).fetchone()
        return row[0] if row else None

    def add_answer(self, answer: Mapping[str, Any], *, wait_s: float | None = None) -> dict[str, Any]:
        """Store one answer (``schema.COLUMNS['answers']`` but id, trial_id and answered_at, which
        the Store sets: trial_id is the finished trial at ``after_index`` for an after_trial answer).

        AlreadyAnswered when the participant answered this item there before; the stored row otherwise.
        """
        row = _encode("answers", {**answer, "answered_at": utc_now()})

        def job(db: Database) -> dict[str, Any]:
            with db.atomic():
                if row["occasion"] == "after_trial":
                    found = db.execute(
                        "SELECT id FROM trials WHERE participant_id = ? AND plan_index = ? AND status = "
                        "'finished' ORDER BY id DESC LIMIT 1",
                        [row["participant_id"], row["after_index"]],
                    ).fetchone()
                    row["trial_id"] = found[0] if found else None
                try:
                    row["id"] = int(db["answers"].insert(row).last_pk)
                except sqlite3.IntegrityError:
                    raise AlreadyAnswered(
                        f"item {row['item_id']!r} of {row['questionnaire_id']!r} is already answered here"
                    ) from None
            return row

        return self._call(job, "add_answer", wait_s)

    def list_answers(self, participant_id: str | None = None) -> list[dict[str, Any]]:
        """Every stored answer (or one participant's) in order of storing."""
        if participant_id is None:
            return self._rows("answers", "SELECT * FROM answers ORDER BY id")
        return self._rows(
            "answers", "SELECT * FROM answers WHERE participant_id = ? ORDER BY id", [participant_id]
        )

    def list_questionnaires(self) -> list[dict[str, Any]]:
        """Every questionnaire definition a server ran with (definition parsed), oldest first."""
        return self._rows("questionnaires", "SELECT * FROM questionnaires ORDER BY first_loaded_at, sha256")

    # simulated studies (``app.storage.study_sink``): a studies row, then finished 'sim' trials

    @property
    def closed(self) -> bool:
        """Whether ``close`` was called."""
        return self._closed

    def create_study(self, config: Mapping[str, Any]) -> int:
        """A new 'running' study with ``config`` (JSON); its id."""
        row = _encode("studies", {"created_at": utc_now(), "config": config, "status": "running"})
        return self._call(lambda db: int(db["studies"].insert(row).last_pk), "create_study")

    def queue_study_trial(self, trial: Mapping[str, Any], *, settings_json: str) -> None:
        """Queue one finished trial of a study (a ``trials`` row; its settings already as JSON, the
        same text for every trial of a study); written in order by the writer, not waited for."""
        row = _encode("trials", trial)
        row["settings"] = settings_json

        def job(db: Database) -> None:
            with db.atomic():
                db["trials"].insert(row)

        self._fire(job, "study_trial")

    def end_study(self, study_id: int, status: str) -> None:
        """Mark a study ``status`` ('finished' or 'incomplete') now, after its queued trials."""

        def job(db: Database) -> None:
            db.execute(
                "UPDATE studies SET status = ?, finished_at = ? WHERE id = ?", [status, utc_now(), study_id]
            )

        self._call(job, "end_study")


def read_tick_positions(
    conn: sqlite3.Connection, trial_ids: Iterable[int]
) -> dict[int, list[dict[str, Any]]]:
    """The robots' positions (step, ego_x, ego_y, opponent_x, opponent_y [m]) of each trial's
    ticks, in step order, by trial id (a trial without ticks is left out); any connection to a
    RaceLab database (the store's, or a read-only one)."""
    ids = sorted({int(i) for i in trial_ids})
    out: dict[int, list[dict[str, Any]]] = {}
    for start in range(0, len(ids), 500):  # SQLite's variable limit
        chunk = ids[start : start + 500]
        marks = ",".join("?" * len(chunk))
        for row in conn.execute(
            "SELECT trial_id, step, ego_x, ego_y, opponent_x, opponent_y FROM ticks "
            f"WHERE trial_id IN ({marks}) ORDER BY trial_id, step",
            chunk,
        ):
            out.setdefault(row[0], []).append(
                {"step": row[1], "ego_x": row[2], "ego_y": row[3], "opponent_x": row[4], "opponent_y": row[5]}
            )
    return out


def _delete_race_rows(db: Database, participant_id: str) -> dict[str, int]:
    """Delete the ticks, decisions, inputs and chaser rows of a participant's trials, and their
    inputs in shared races of others' trials (unlinked from those: ``_unlink_from_shared_trials``);
    the rows deleted per table [-]. Their trials' own rows are the caller's to delete, last."""
    _unlink_from_shared_trials(db, participant_id)
    owned = "trial_id IN (SELECT id FROM trials WHERE participant_id = ?)"
    deleted = {
        table: db.execute(f"DELETE FROM {table} WHERE {owned}", [participant_id]).rowcount
        for table in ("ticks", "decisions", "inputs", "trial_chasers")
    }
    deleted["inputs"] += db.execute("DELETE FROM inputs WHERE participant_id = ?", [participant_id]).rowcount
    return deleted


def _unlink_from_shared_trials(db: Database, participant_id: str) -> None:
    """In the shared races of others' trials: the participant's inputs at every tick
    (``ticks.chasers``: steering, throttle, brake, input_stale of their chaser) become null and
    their chaser row no longer names them; their robot's states stay (the others' race too)."""
    rows = db.execute(
        "SELECT trial_id, chaser FROM trial_chasers WHERE participant_id = ? "
        "AND trial_id NOT IN (SELECT id FROM trials WHERE participant_id = ?)",
        [participant_id, participant_id],
    ).fetchall()
    for trial_id, chaser in rows:
        path = f"$[{int(chaser) - 1}]"
        nulls = ", ".join(f"'{path}[{i}]', NULL" for i in range(6, 10))
        db.execute(
            f"UPDATE ticks SET chasers = json_set(chasers, {nulls}) WHERE trial_id = ? AND chasers IS NOT NULL",
            [trial_id],
        )
    db.execute("UPDATE trial_chasers SET participant_id = NULL WHERE participant_id = ?", [participant_id])

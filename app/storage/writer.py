"""The Store's writer thread: one connection, jobs in order, telemetry batched, lock waits retried.

Every write of a Store runs on this thread, inside ``BEGIN IMMEDIATE`` (the write lock is taken up
front: in WAL mode a deferred transaction that upgrades from read to write fails at once with
"database is locked" instead of waiting on the busy timeout). The connection's busy timeout is
short (``BUSY_TIMEOUT_MS``); when another process holds the lock longer, the writer retries with
exponential backoff (``RETRY_FIRST_S`` doubling to ``RETRY_MAX_S``) instead of failing:

- telemetry (ticks, decisions, inputs) stays in memory, in order, until it is written; while the
  lock is away new rows keep arriving and are buffered. The rows held (queued and buffered) are
  bounded by ``max_pending_rows``; rows beyond it are dropped and counted (``WriterStats``);
- a job (a participant, a trial row, a status) is retried until it succeeds, or, if its caller
  gave a deadline, until then: it then fails with ``StoreBusy`` (the API answers 503).

``WriterStats`` measures what is held, retried, written and dropped.
"""

from __future__ import annotations

import contextlib
import logging
import queue
import sqlite3
import threading
import time
from collections.abc import Callable, Iterable, Iterator
from concurrent.futures import Future
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from sqlite_utils import Database

log = logging.getLogger(__name__)

BUSY_TIMEOUT_MS = 200
"""How long one attempt waits for another connection's lock before the writer backs off [ms]."""

RETRY_FIRST_S = 0.05
"""First backoff after a failed attempt to get the write lock [s]; it doubles each time."""

RETRY_MAX_S = 1.0
"""Longest backoff between two attempts [s]."""

MAX_PENDING_ROWS = 200_000
"""Telemetry rows held in memory (queued and buffered) at most; beyond, rows are dropped [-].

40 sessions make about 2,700 rows per second (ticks, decisions and 60 Hz inputs): over a minute
of a lost write lock.
"""


INPUT_BATCH_FACTOR = 4
"""The input stream (up to 60 Hz) is inserted in batches this many times ``batch_rows`` long [-]."""


class StoreBusy(RuntimeError):
    """The database's write lock was not free in time (another process holds it); try again later."""

    def __init__(self, message: str, retry_after_s: float = 2.0):
        super().__init__(message)
        self.retry_after_s = retry_after_s
        """Seconds after which a retry may succeed [s]."""


def insert_rows(db: Database, table: str, rows: list[dict[str, Any]]) -> None:
    """Insert ``rows`` into ``table`` (inside the caller's transaction).

    Rows that share one column order (every telemetry batch) go through one prepared statement:
    sqlite-utils' ``insert_all`` re-encodes every value and costs about 5 x more per row (5.6 vs
    1.2 ms for 100 input rows), which at 40 sessions was a tenth of the server's GIL time. Rows
    with different columns go through ``insert_all``.
    """
    if not rows:
        return
    columns = tuple(rows[0])
    if any(tuple(row) != columns for row in rows):
        db[table].insert_all(rows)
        return
    names = ", ".join('"' + column.replace('"', '""') + '"' for column in columns)
    marks = ", ".join("?" * len(columns))
    sql = f'INSERT INTO "{table}" ({names}) VALUES ({marks})'
    db.conn.executemany(sql, [tuple(row.values()) for row in rows])


def is_lock_error(error: BaseException) -> bool:
    """Whether ``error`` is SQLite's 'database is locked' / 'busy' (another connection holds the lock)."""
    if not isinstance(error, sqlite3.OperationalError):
        return False
    text = str(error).lower()
    return "locked" in text or "busy" in text


@contextlib.contextmanager
def immediate(db: Database) -> Iterator[Database]:
    """A write transaction that takes the write lock at its start (``BEGIN IMMEDIATE``).

    Nested inside an open transaction it is a savepoint (``db.atomic()``).
    """
    if db.conn.in_transaction:
        with db.atomic():
            yield db
        return
    db.conn.execute("BEGIN IMMEDIATE")
    try:
        yield db
    except BaseException:
        db.rollback()
        raise
    try:
        db.conn.execute("COMMIT")
    except BaseException:
        db.rollback()
        raise


@dataclass
class WriterStats:
    """What the writer holds and has done, for the experimenter and the README's figures.

    pending_rows: telemetry rows queued or buffered, not yet written [-]; peak_pending_rows: the
    most ever held [-]; written_rows [-]; dropped_rows: rows refused because ``max_pending_rows``
    were held, or rejected by SQLite [-]; lock_retries: attempts that found the lock taken [-];
    longest_wait_s: longest time a write waited for the lock [s]; busy_failures: jobs that gave up
    at their caller's deadline [-]; queued_jobs: jobs waiting [-].
    """

    pending_rows: int = 0
    peak_pending_rows: int = 0
    written_rows: int = 0
    dropped_rows: int = 0
    lock_retries: int = 0
    longest_wait_s: float = 0.0
    busy_failures: int = 0
    queued_jobs: int = 0
    max_pending_rows: int = MAX_PENDING_ROWS


@dataclass
class Job:
    """A unit of work for the writer: ``fn(db)`` in one transaction, its result in ``future``.

    deadline: monotonic time after which a job still waiting for the lock fails with StoreBusy;
    None: retry until it succeeds.
    """

    fn: Callable[[Database], Any]
    future: Future
    name: str
    deadline: float | None = None


@dataclass
class Telemetry:
    """Rows of one table and trial, to buffer; ``finish(row)``, if given, completes a row's
    encoding on the writer thread (the JSON columns) before it is buffered."""

    table: str
    trial_id: int
    rows: list[dict[str, Any]]
    finish: Callable[[dict[str, Any]], None] | None = None


@dataclass
class _Buffer:
    rows: list[dict[str, Any]] = field(default_factory=list)
    deadline: float = 0.0


STOP = object()
"""Queue item that ends the writer thread after it wrote everything buffered."""


class Writer:
    """The thread that owns the Database: runs jobs in order and batches telemetry.

    batch_rows: rows of one trial and table buffered before an insert [-]; batch_s: longest a row
    waits before it is inserted [s]; max_pending_rows: telemetry rows held at most [-].
    """

    def __init__(
        self, path: Path, *, batch_rows: int, batch_s: float, max_pending_rows: int = MAX_PENDING_ROWS
    ):
        self.path = path
        self.batch_rows = batch_rows
        self.batch_s = batch_s
        self.queue: queue.SimpleQueue = queue.SimpleQueue()
        self.buffers: dict[tuple[str, int], _Buffer] = {}
        self.stats = WriterStats(max_pending_rows=max_pending_rows)
        self._stats_lock = threading.Lock()
        self._retry_at = 0.0  # no telemetry insert is tried before this (monotonic) [s]
        self._backoff = RETRY_FIRST_S
        self._locked_since: float | None = None
        self._dropping = False
        self.thread = threading.Thread(
            target=self._run, name=f"racelab-store-writer[{path.name}]", daemon=True
        )

    # --- from any thread ---
    def put_job(self, job: Job) -> None:
        """Queue a job."""
        with self._stats_lock:
            self.stats.queued_jobs += 1
        self.queue.put(job)

    def put_telemetry(self, item: Telemetry) -> bool:
        """Queue telemetry rows; False (and counted as dropped) when ``max_pending_rows`` are held."""
        count = len(item.rows)
        with self._stats_lock:
            stats = self.stats
            if stats.pending_rows + count > stats.max_pending_rows:
                stats.dropped_rows += count
                if not self._dropping:
                    self._dropping = True
                    log.error(
                        "the store holds %d unwritten telemetry rows (the limit): dropping new rows "
                        "until the database can be written again",
                        stats.pending_rows,
                    )
                return False
            self._dropping = False
            stats.pending_rows += count
            stats.peak_pending_rows = max(stats.peak_pending_rows, stats.pending_rows)
        self.queue.put(item)
        return True

    def snapshot(self) -> dict[str, Any]:
        """The current ``WriterStats`` as a dict."""
        with self._stats_lock:
            return asdict(self.stats)

    # --- used by jobs, on the writer thread only ---
    def take(self, table: str, trial_id: int) -> list[dict[str, Any]]:
        """Remove and return the buffered rows of one trial and table (count them written on success)."""
        buffer = self.buffers.pop((table, trial_id), None)
        return buffer.rows if buffer is not None else []

    def taken_written(self, count: int) -> None:
        """Rows removed with ``take`` were written."""
        self._written(count)

    def put_back(self, table: str, trial_id: int, rows: list[dict[str, Any]]) -> None:
        """Return rows taken by a job that failed, ahead of any buffered since."""
        if rows:
            buffer = self.buffers.setdefault((table, trial_id), _Buffer(deadline=time.monotonic()))
            buffer.rows[:0] = rows

    def drop(self, trial_ids: Iterable[int]) -> None:
        """Forget the buffered rows of these trials (they were deleted)."""
        ids = set(trial_ids)
        for key in [k for k in self.buffers if k[1] in ids]:
            self._released(len(self.buffers.pop(key).rows))

    def flush_all(self, db: Database) -> None:
        """Insert every buffered row (inside the calling job's transaction)."""
        for key in list(self.buffers):
            self._flush(db, key)

    def flush_trial(self, db: Database, trial_id: int) -> None:
        """Insert the buffered rows of one trial (inside the calling job's transaction)."""
        for key in [k for k in self.buffers if k[1] == trial_id]:
            self._flush(db, key)

    # --- the thread ---
    def _written(self, count: int) -> None:
        with self._stats_lock:
            self.stats.pending_rows -= count
            self.stats.written_rows += count

    def _released(self, count: int) -> None:
        with self._stats_lock:
            self.stats.pending_rows -= count

    def _lock_failed(self, error: BaseException, what: str) -> float:
        """Count a failed attempt; the backoff to wait before the next one [s]."""
        now = time.monotonic()
        if self._locked_since is None:
            self._locked_since = now
            log.warning(
                "database %s is locked by another connection (%s); retrying %s", self.path, error, what
            )
        with self._stats_lock:
            self.stats.lock_retries += 1
            self.stats.longest_wait_s = max(self.stats.longest_wait_s, now - self._locked_since)
        wait, self._backoff = self._backoff, min(RETRY_MAX_S, self._backoff * 2)
        return wait

    def _lock_got(self) -> None:
        if self._locked_since is not None:
            waited = time.monotonic() - self._locked_since
            with self._stats_lock:
                self.stats.longest_wait_s = max(self.stats.longest_wait_s, waited)
            log.warning("database %s writable again after %.2f s", self.path, waited)
        self._locked_since, self._backoff, self._retry_at = None, RETRY_FIRST_S, 0.0

    def _flush(self, db: Database, key: tuple[str, int]) -> bool:
        """Insert one buffer; False (rows kept) if the lock was not free."""
        table, trial_id = key
        rows = self.buffers[key].rows
        try:
            with immediate(db):
                insert_rows(db, table, rows)
        except sqlite3.DatabaseError as error:
            if is_lock_error(error):
                raise
            log.warning(
                "batch of %d %s of trial %d failed (%s); inserting one by one",
                len(rows),
                table,
                trial_id,
                error,
            )
            del self.buffers[key]
            lost = 0
            for row in rows:
                try:
                    with immediate(db):
                        db[table].insert(row)
                except sqlite3.DatabaseError as row_error:
                    if is_lock_error(row_error):
                        raise
                    lost += 1
                    log.error(
                        "lost %s row step=%s of trial %d: %s", table, row.get("step"), trial_id, row_error
                    )
            self._written(len(rows) - lost)
            if lost:
                self._released(lost)
                with self._stats_lock:
                    self.stats.dropped_rows += lost
                log.error("lost %d of %d %s rows of trial %d", lost, len(rows), table, trial_id)
            return True
        del self.buffers[key]
        self._written(len(rows))
        return True

    def _try_flush(self, db: Database, keys: list[tuple[str, int]]) -> None:
        """Insert these buffers, each in its own transaction; on a lock, back off and keep the rest."""
        if time.monotonic() < self._retry_at:
            return
        for key in keys:
            if key not in self.buffers:
                continue
            try:
                self._flush(db, key)
            except sqlite3.DatabaseError as error:
                if not is_lock_error(error):
                    raise
                self._retry_at = time.monotonic() + self._lock_failed(error, "telemetry")
                return
            self._lock_got()

    def _buffer(self, db: Database, item: Telemetry) -> None:
        key = (item.table, item.trial_id)
        buffer = self.buffers.get(key)
        if buffer is None:
            buffer = self.buffers[key] = _Buffer(deadline=time.monotonic() + self.batch_s)
        if item.finish is not None:
            for row in item.rows:
                item.finish(row)
        buffer.rows.extend(item.rows)
        limit = self.batch_rows * (INPUT_BATCH_FACTOR if item.table == "inputs" else 1)
        if len(buffer.rows) >= limit:
            self._try_flush(db, [key])

    def _flush_due(self, db: Database) -> None:
        now = time.monotonic()
        self._try_flush(db, [k for k, b in self.buffers.items() if b.deadline <= now])

    def _timeout(self) -> float | None:
        if not self.buffers:
            return None
        due = min(b.deadline for b in self.buffers.values())
        return max(0.0, max(due, self._retry_at) - time.monotonic())

    def _run_job(self, db: Database, job: Job) -> None:
        """Run the job in one IMMEDIATE transaction, retrying while the lock is taken."""
        while True:
            try:
                with immediate(db):
                    result = job.fn(db)
            except BaseException as error:
                if not is_lock_error(error):
                    job.future.set_exception(error)
                    return
                wait = self._lock_failed(error, job.name)
                if job.deadline is not None and time.monotonic() + wait > job.deadline:
                    with self._stats_lock:
                        self.stats.busy_failures += 1
                    job.future.set_exception(
                        StoreBusy(f"the database is locked by another process ({job.name} not written)")
                    )
                    return
                time.sleep(wait)
                continue
            self._lock_got()
            job.future.set_result(result)
            return

    def _open(self) -> Database:
        self.path.parent.mkdir(parents=True, exist_ok=True)
        while True:
            db = Database(self.path)
            try:
                db.conn.execute(f"PRAGMA busy_timeout = {BUSY_TIMEOUT_MS}")
                db.conn.execute("PRAGMA foreign_keys = ON")
                db.enable_wal()
                return db
            except sqlite3.OperationalError as error:
                db.close()
                if not is_lock_error(error):
                    raise
                time.sleep(self._lock_failed(error, "opening"))

    def _run(self) -> None:
        db: Database | None = None
        open_error: BaseException | None = None
        try:
            db = self._open()
        except BaseException as error:  # reported to every job's future
            open_error = error
        while True:
            try:
                item = self.queue.get(timeout=self._timeout())
            except queue.Empty:
                item = None
            if item is STOP:
                break
            if isinstance(item, Job):
                with self._stats_lock:
                    self.stats.queued_jobs -= 1
            if db is None:
                if isinstance(item, Job) and item.future.set_running_or_notify_cancel():
                    item.future.set_exception(open_error or RuntimeError("database not open"))
                elif isinstance(item, Telemetry):
                    self._released(len(item.rows))
                continue
            if isinstance(item, Telemetry):
                self._buffer(db, item)
            elif isinstance(item, Job) and item.future.set_running_or_notify_cancel():
                self._run_job(db, item)
            self._flush_due(db)
        if db is not None:
            try:
                self._close_flush(db)
            finally:
                db.close()

    def _close_flush(self, db: Database) -> None:
        """At the end, write every buffered row, waiting for the lock as long as it takes."""
        while self.buffers:
            self._retry_at = 0.0
            self._try_flush(db, list(self.buffers))
            if self.buffers:
                time.sleep(max(0.0, self._retry_at - time.monotonic()))

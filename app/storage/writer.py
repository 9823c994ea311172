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
import errno
import logging
import os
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

CHECKPOINT_PATIENCE_S = 5.0
"""How long the WAL checkpoint after an erasure is retried while readers hold it up [s]."""

RETRY_FIRST_S = 0.05
"""First backoff after a failed attempt to get the write lock [s]; it doubles each time."""

RETRY_MAX_S = 1.0
"""Longest backoff between two attempts [s]."""

MAX_PENDING_ROWS = 200_000
"""Telemetry rows held in memory (queued and buffered) at most; beyond, rows are dropped [-].

40 sessions make about 2,700 rows per second (ticks, decisions and 60 Hz inputs): over a minute
of a lost write lock.
"""


CLOSE_FAULT_WAIT_S = 5.0
"""At close, how long the writer keeps trying to write buffered rows through a storage fault [s]."""

INPUT_BATCH_FACTOR = 4
"""The input stream (up to 60 Hz) is inserted in batches this many times ``batch_rows`` long [-]."""


WATCH_S = 1.0
"""How often the writer checks that its database file is still the one it opened [s]."""

FAULT_KINDS = {
    "full": "the disk is full",
    "read-only": "the database file or its disk is read-only",
    "io": "the disk reports an I/O error",
    "gone": "the database file was deleted or replaced",
}
"""The ways a database can stop taking writes, with what the experimenter is told."""


class StoreFault(RuntimeError):
    """The database cannot be written now (``kind``: one of ``FAULT_KINDS``); nothing was written.

    ``http_status``: 507 for a full disk, 503 otherwise (the API's answer).
    """

    def __init__(self, kind: str, message: str):
        super().__init__(message)
        self.kind = kind
        self.http_status = 507 if kind == "full" else 503


def fault_kind(error: BaseException) -> str | None:
    """Which ``FAULT_KINDS`` entry ``error`` is (SQLite's full / read-only / I/O / cannot-open
    errors, or the OS's), or None for any other error (a bug or a constraint)."""
    if isinstance(error, StoreFault):
        return error.kind
    if isinstance(error, OSError):
        return "full" if error.errno == errno.ENOSPC else "io"
    if not isinstance(error, sqlite3.DatabaseError):
        return None
    text = str(error).lower()
    if "full" in text:
        return "full"
    if "readonly" in text or "read-only" in text:
        return "read-only"
    if "i/o" in text or "disk image is malformed" in text:
        return "io"
    if "unable to open" in text:
        return "gone"
    return None


def check_writable(path: Path) -> None:
    """StoreFault('read-only') when the database file, its WAL or its shared-memory index exists
    but may not be written (read-only, immutable, or on a read-only mount).

    Checked before every write: SQLite maps the ``-shm`` file into memory, and a write into that
    mapping once the file is read-only kills the process with SIGBUS instead of raising an error.
    """
    for name in (path.name, f"{path.name}-wal", f"{path.name}-shm"):
        part = path.with_name(name)
        if not os.access(part, os.W_OK) and part.exists():
            raise StoreFault("read-only", f"{FAULT_KINDS['read-only']} ({part} cannot be written)")


def file_identity(path: Path) -> tuple[int, int] | None:
    """(device, inode) of the file at ``path``, None when there is none."""
    try:
        info = path.stat()
    except OSError:
        return None
    return info.st_dev, info.st_ino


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
    """What the writer holds and has done, for the experimenter and the figures of app/storage/README.md.

    pending_rows: telemetry rows queued or buffered, not yet written [-]; peak_pending_rows: the
    most ever held [-]; written_rows [-]; dropped_rows: rows refused because ``max_pending_rows``
    were held, or rejected by SQLite [-]; lock_retries: attempts that found the lock taken [-];
    longest_wait_s: longest time a write waited for the lock [s]; busy_failures: jobs that gave up
    at their caller's deadline [-]; queued_jobs: jobs waiting [-]; fault_kind / fault /
    fault_since_unix_s: a storage fault (``FAULT_KINDS``), what it is, since when (UTC seconds).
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
    fault: str | None = None
    """Why the database takes no writes now (``FAULT_KINDS`` text and SQLite's error), None when it does."""
    fault_kind: str | None = None
    fault_since_unix_s: float | None = None
    recovered_to: str | None = None
    """Where the data of a deleted or replaced database file was copied to, if it was."""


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
    checkpoint: bool = False
    """After the commit, copy the WAL into the database file and truncate it (``checkpoint``):
    for an erasure, so no old copy of an erased page is left in the -wal file."""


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
        self._identity: tuple[int, int] | None = None  # (device, inode) of the file opened
        self._next_watch = 0.0
        self._job_flushed: list[tuple[tuple[str, int], int]] | None = None
        """In a job: buffers inserted by it, removed only once its transaction commits."""
        self.gone = False
        """The database file was deleted or replaced: nothing more is written (``_file_gone``)."""
        self.stopping = threading.Event()
        """Set by the Store's close: a write that meets a storage fault gives up instead of retrying."""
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

    def fault(self) -> StoreFault | None:
        """The storage fault the writer is in now, or None when the database takes writes."""
        with self._stats_lock:
            kind, text = self.stats.fault_kind, self.stats.fault
        return StoreFault(kind, text) if kind is not None and text is not None else None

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

    def _lost(self, count: int) -> None:
        self._released(count)
        with self._stats_lock:
            self.stats.dropped_rows += count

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

    def _faulted(self, kind: str, error: BaseException | str) -> None:
        """Enter (or stay in) a storage fault; logged once when it begins."""
        text = f"{FAULT_KINDS[kind]} ({error}): nothing more is written to {self.path} until it is fixed"
        with self._stats_lock:
            new = self.stats.fault_kind is None
            if new or kind == "gone":
                self.stats.fault_kind, self.stats.fault = kind, text
                self.stats.fault_since_unix_s = self.stats.fault_since_unix_s or time.time()
        if new:
            log.error("database %s cannot be written: %s", self.path, text)

    def _fault_cleared(self) -> None:
        with self._stats_lock:
            kind, since = self.stats.fault_kind, self.stats.fault_since_unix_s
            if kind is None or self.gone:
                return
            self.stats.fault_kind = self.stats.fault = self.stats.fault_since_unix_s = None
        log.warning("database %s takes writes again after %.1f s (%s)", self.path, time.time() - since, kind)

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
        if self._job_flushed is not None and any(k == key for k, _ in self._job_flushed):
            return True  # this job inserted them already
        rows = self.buffers[key].rows
        check_writable(self.path)
        try:
            with immediate(db):
                insert_rows(db, table, rows)
        except sqlite3.DatabaseError as error:
            if is_lock_error(error) or fault_kind(error):
                raise  # the rows stay buffered, in order, for the next attempt
            log.warning(
                "batch of %d %s of trial %d failed (%s); inserting one by one",
                len(rows),
                table,
                trial_id,
                error,
            )
            del self.buffers[key]
            lost = 0
            for i, row in enumerate(rows):
                try:
                    with immediate(db):
                        db[table].insert(row)
                except sqlite3.DatabaseError as row_error:
                    if is_lock_error(row_error) or fault_kind(row_error):
                        self._written(i - lost)  # what went in so far; the rest waits, in order
                        if lost:
                            self._lost(lost)
                        self.put_back(table, trial_id, rows[i:])
                        raise
                    lost += 1
                    log.error(
                        "lost %s row step=%s of trial %d: %s", table, row.get("step"), trial_id, row_error
                    )
            self._written(len(rows) - lost)
            if lost:
                self._lost(lost)
                log.error("lost %d of %d %s rows of trial %d", lost, len(rows), table, trial_id)
            return True
        if self._job_flushed is not None:  # inside a job: its commit may still fail (disk full)
            self._job_flushed.append((key, len(rows)))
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
            except (sqlite3.DatabaseError, OSError, StoreFault) as error:
                locked = is_lock_error(error)
                kind = None if locked else fault_kind(error)
                if not locked and kind is None:
                    raise
                if kind is not None:
                    self._faulted(kind, error)
                self._retry_at = time.monotonic() + self._lock_failed(error, "telemetry")
                return
            self._lock_got()
            self._fault_cleared()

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

    def _timeout(self) -> float:
        if not self.buffers:
            return WATCH_S
        due = min(b.deadline for b in self.buffers.values())
        return min(WATCH_S, max(0.0, max(due, self._retry_at) - time.monotonic()))

    def _watch(self, db: Database) -> None:
        """Every ``WATCH_S``: is the file at the path still the one opened (same device and inode)?"""
        now = time.monotonic()
        if self.gone or now < self._next_watch:
            return
        self._next_watch = now + WATCH_S
        if file_identity(self.path) != self._identity:
            self._file_gone(db)

    def _file_gone(self, db: Database) -> None:
        """The file was deleted or replaced: write what is buffered into the open (unlinked) file,
        copy all of it beside the path, and take no more writes (one log line says where it went)."""
        self.gone = True
        now = file_identity(self.path)
        recovered: Path | None = self.path.with_name(
            f"{self.path.stem}.recovered-{time.strftime('%Y%m%dT%H%M%SZ', time.gmtime())}{self.path.suffix}"
        )
        try:
            for key in list(self.buffers):
                self._flush(db, key)
            target = sqlite3.connect(recovered)
            try:
                db.conn.backup(target)
            finally:
                target.close()
        except (sqlite3.Error, OSError, StoreFault) as error:
            log.error("could not copy the open database to %s: %s", recovered, error)
            recovered = None
        where = f"its data is copied to {recovered}" if recovered else "its data could not be copied"
        with self._stats_lock:
            self.stats.recovered_to = str(recovered) if recovered else None
        self._faulted(
            "gone",
            f"the file now at {self.path} is {'another file' if now else 'missing'}; racing stops; {where}",
        )

    def _run_job(self, db: Database, job: Job) -> None:
        """Run the job in one IMMEDIATE transaction, retrying while the lock is taken.

        On a storage fault a job with a deadline (an API write) fails at once with StoreFault; one
        without (a session's trial row or result) is retried until the fault passes, unless the
        file is gone or the store is closing.
        """
        while True:
            if self.gone:
                job.future.set_exception(self.fault() or StoreFault("gone", FAULT_KINDS["gone"]))
                return
            self._job_flushed = []
            try:
                check_writable(self.path)
                with immediate(db):
                    result = job.fn(db)
            except BaseException as error:
                self._job_flushed = None  # rolled back: the buffers it inserted stay buffered
                kind = None if is_lock_error(error) else fault_kind(error)
                if kind is not None:
                    self._faulted(kind, error)
                    if job.deadline is not None or self.stopping.is_set():
                        job.future.set_exception(self.fault() or StoreFault(kind, str(error)))
                        return
                    time.sleep(self._lock_failed(error, job.name))
                    continue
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
            flushed, self._job_flushed = self._job_flushed, None
            for key, count in flushed:  # committed: now they are written
                if key in self.buffers:
                    del self.buffers[key]
                    self._written(count)
            self._lock_got()
            self._fault_cleared()
            if job.checkpoint:
                self.checkpoint(db)
            job.future.set_result(result)
            return

    def checkpoint(self, db: Database, patience_s: float = CHECKPOINT_PATIENCE_S) -> bool:
        """Write every WAL frame into the database file and truncate the -wal file to 0 bytes
        (``PRAGMA wal_checkpoint(TRUNCATE)``, outside any transaction); retried while a reader's
        snapshot or another process holds it up, for at most ``patience_s`` [s]. Whether it
        completed (logged when not)."""
        give_up = time.monotonic() + patience_s
        wait = 0.01
        while True:
            try:
                busy = db.conn.execute("PRAGMA wal_checkpoint(TRUNCATE)").fetchone()[0]
            except sqlite3.OperationalError as error:
                if not is_lock_error(error):
                    raise
                busy = 1
            if not busy:
                return True
            if time.monotonic() + wait > give_up:
                log.warning("WAL checkpoint not completed within %.0f s (readers held it up)", patience_s)
                return False
            time.sleep(wait)
            wait = min(2 * wait, 0.2)

    def _open(self) -> Database:
        self.path.parent.mkdir(parents=True, exist_ok=True)
        while True:
            db = Database(self.path)
            try:
                db.conn.execute(f"PRAGMA busy_timeout = {BUSY_TIMEOUT_MS}")
                db.conn.execute("PRAGMA foreign_keys = ON")
                # deleted rows and the old versions of changed ones are overwritten with zeros
                db.conn.execute("PRAGMA secure_delete = ON")
                db.enable_wal()
                self._identity = file_identity(self.path)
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
            self._watch(db)
            if isinstance(item, Telemetry):
                if self.gone:  # nowhere to write it: counted and dropped
                    self._lost(len(item.rows))
                    continue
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
        """At the end, write every buffered row, waiting for the lock as long as it takes; on a
        storage fault for at most ``CLOSE_FAULT_WAIT_S``, then the rows left are counted lost."""
        give_up = time.monotonic() + CLOSE_FAULT_WAIT_S
        while self.buffers and not self.gone:
            self._retry_at = 0.0
            self._try_flush(db, list(self.buffers))
            if self.buffers:
                if self.stats.fault_kind is not None and time.monotonic() > give_up:
                    break
                time.sleep(max(0.0, self._retry_at - time.monotonic()))
        left = sum(len(b.rows) for b in self.buffers.values())
        if left:
            self._lost(left)
            log.error(
                "closing %s: %d telemetry rows could not be written (%s)", self.path, left, self.stats.fault
            )
            self.buffers.clear()

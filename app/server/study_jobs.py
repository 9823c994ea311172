"""Simulated studies launched from the dashboard, run in the background with their progress.

A job runs a ``StudyPlan`` in worker processes (spawned, so the server's threads and sockets
are never forked; the server process only collects the summaries) and stores every trial
through a ``StudySink`` as participant 'sim', in the same tables as ``racelab study --db``.
One job runs at a time; a cancelled job keeps the trials it finished and its study is marked
'incomplete'.
"""

from __future__ import annotations

import logging
import multiprocessing
import threading
import time
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from app.race.study import StudyPlan, init_worker, run_chunk
from app.storage.store import utc_now
from app.storage.study_sink import StudySink

log = logging.getLogger(__name__)

CHUNK_TRIALS = 4
"""Trials a worker runs per task: small, so progress and cancelling are prompt [-]."""

JOB_STATUSES = ("running", "finished", "cancelled", "failed")
"""A job runs, then finishes, is cancelled or fails."""


class JobBusy(RuntimeError):
    """Another study is still running."""


@dataclass
class StudyJob:
    """One launched study and how far it got.

    done, total: trials stored and planned [-]; study_id: its ``studies`` row once created;
    started, finished: ISO-8601 UTC; elapsed_s: wall time so far [s].
    """

    id: int
    plan: StudyPlan
    workers: int
    total: int
    status: str = "running"
    done: int = 0
    study_id: int | None = None
    error: str | None = None
    started: str = field(default_factory=utc_now)
    finished: str | None = None
    _t0: float = field(default_factory=time.monotonic)
    _t1: float | None = None
    cancel_requested: threading.Event = field(default_factory=threading.Event)

    def to_dict(self) -> dict[str, Any]:
        """JSON view: id, status, done, total, fraction, elapsed_s and eta_s [s], study_id, config."""
        elapsed = (self._t1 or time.monotonic()) - self._t0
        fraction = self.done / self.total if self.total else 1.0
        eta = elapsed / fraction - elapsed if 0 < fraction < 1 and self.status == "running" else None
        return {
            "id": self.id,
            "status": self.status,
            "done": self.done,
            "total": self.total,
            "fraction": fraction,
            "elapsed_s": elapsed,
            "eta_s": eta,
            "study_id": self.study_id,
            "error": self.error,
            "started": self.started,
            "finished": self.finished,
            "workers": self.workers,
            "config": {
                "opponents": list(self.plan.opponents),
                "controllers": list(self.plan.controllers),
                "trials": self.plan.trials,
                "seed": self.plan.seed,
            },
        }


class StudyJobs:
    """The server's study jobs; ``db`` is the server's SQLite file."""

    def __init__(self, db: Path):
        self.db = Path(db)
        self._lock = threading.Lock()
        self._jobs: dict[int, StudyJob] = {}
        self._threads: dict[int, threading.Thread] = {}

    def launch(self, plan: StudyPlan, *, workers: int = 1) -> StudyJob:
        """Start ``plan`` in the background with ``workers`` processes; JobBusy if one is running."""
        if workers < 1:
            raise ValueError(f"workers must be >= 1, got {workers}")
        with self._lock:
            if any(job.status == "running" for job in self._jobs.values()):
                raise JobBusy("a simulated study is already running; wait for it or cancel it")
            job = StudyJob(id=len(self._jobs) + 1, plan=plan, workers=workers, total=len(plan.tasks()))
            self._jobs[job.id] = job
            thread = threading.Thread(target=self._run, args=(job,), name=f"study-job-{job.id}", daemon=True)
            self._threads[job.id] = thread
        thread.start()
        return job

    def get(self, job_id: int) -> StudyJob | None:
        """The job, or None."""
        return self._jobs.get(job_id)

    def list(self) -> list[StudyJob]:
        """Every job of this server run, oldest first."""
        return list(self._jobs.values())

    def cancel(self, job_id: int) -> StudyJob | None:
        """Ask a running job to stop after the trials in progress; None for an unknown id."""
        job = self._jobs.get(job_id)
        if job is not None and job.status == "running":
            job.cancel_requested.set()
        return job

    def wait(self, job_id: int, timeout: float | None = None) -> bool:
        """Wait until the job's thread ends (timeout [s]); True if it ended."""
        thread = self._threads.get(job_id)
        if thread is None:
            return True
        thread.join(timeout)
        return not thread.is_alive()

    def close(self, timeout: float = 30.0) -> None:
        """Cancel running jobs and wait for them (timeout [s] each)."""
        for job in self.list():
            self.cancel(job.id)
        for job_id in list(self._threads):
            self.wait(job_id, timeout)

    def _run(self, job: StudyJob) -> None:
        plan = job.plan
        tasks = plan.tasks()
        chunks = [tasks[i : i + CHUNK_TRIALS] for i in range(0, len(tasks), CHUNK_TRIALS)]
        sink: StudySink | None = None
        status, error_text = "failed", None
        try:
            sink = StudySink(self.db, plan)
            job.study_id = sink.study_id
            log.info(
                "study job %d: study %d, %d trials, %d workers", job.id, sink.study_id, job.total, job.workers
            )
            context = multiprocessing.get_context("spawn")
            with ProcessPoolExecutor(
                max_workers=job.workers,
                mp_context=context,
                initializer=init_worker,
                initargs=(plan.settings.to_dict(),),
            ) as pool:
                pending = {pool.submit(run_chunk, chunk) for chunk in chunks}
                while pending:
                    done, pending = wait(pending, timeout=0.2, return_when=FIRST_COMPLETED)
                    for future in done:
                        for summary in future.result():
                            sink.add(summary)
                            job.done += 1
                    if job.cancel_requested.is_set():
                        for future in pending:
                            future.cancel()
                        break
            status = "cancelled" if job.cancel_requested.is_set() and job.done < job.total else "finished"
        except Exception as error:  # reported on the job; the server goes on
            log.exception("study job %d failed", job.id)
            error_text = f"{type(error).__name__}: {error}"
        finally:
            if sink is not None:
                try:
                    sink.close()  # writes what is queued and ends the study row
                except Exception as error:
                    log.exception("study job %d: closing its study failed", job.id)
                    status, error_text = "failed", error_text or f"{type(error).__name__}: {error}"
            # only now, with everything written, does the job stop being 'running'
            job._t1 = time.monotonic()
            job.finished = utc_now()
            job.error = error_text
            job.status = status
            log.info("study job %d %s: %d of %d trials", job.id, job.status, job.done, job.total)

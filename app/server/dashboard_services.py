"""The dashboard's background services (study jobs, telemetry re-runs, replay recordings),
started and stopped with the app (``main.lifespan``)."""

from __future__ import annotations

import threading
from collections import OrderedDict
from pathlib import Path
from typing import Annotated, Any

from fastapi import Depends, Request

from app.race.telemetry import Recomputer
from app.server.study_jobs import StudyJobs

REPLAY_CACHE_SIZE = 16
"""Recordings of ended trials kept in memory [-]."""


class DashboardServices:
    """Background services of the dashboard: study jobs, telemetry re-runs, replay recordings."""

    def __init__(self, db: Path):
        self.jobs = StudyJobs(db)
        self.recomputer = Recomputer()
        self._recorder: Any = None
        self._recorder_lock = threading.Lock()
        self._cache: OrderedDict[tuple, bytes] = OrderedDict()
        self._cache_lock = threading.Lock()

    def recorder(self) -> Any:
        """The replay recorder, started on first use."""
        with self._recorder_lock:
            if self._recorder is None:
                from app.viz.replay import ReplayRecorder

                self._recorder = ReplayRecorder()
            return self._recorder

    def cached(self, key: tuple) -> bytes | None:
        """A kept recording, or None."""
        with self._cache_lock:
            data = self._cache.get(key)
            if data is not None:
                self._cache.move_to_end(key)
            return data

    def keep(self, key: tuple, data: bytes) -> None:
        """Keep a recording, forgetting the least recently used beyond ``REPLAY_CACHE_SIZE``."""
        with self._cache_lock:
            self._cache[key] = data
            while len(self._cache) > REPLAY_CACHE_SIZE:
                self._cache.popitem(last=False)

    def close(self) -> None:
        """Cancel running studies and stop the recorder."""
        self.jobs.close()
        if self._recorder is not None:
            self._recorder.close()


def get_services(request: Request) -> DashboardServices:
    """The dashboard's services."""
    return request.app.state.dashboard


Services = Annotated[DashboardServices, Depends(get_services)]


def running_job(services: DashboardServices) -> dict | None:
    """The running simulated study's job, if any."""
    running = [job.to_dict() for job in services.jobs.list() if job.status == "running"]
    return running[-1] if running else None

"""Simulated studies into the database: each trial summary becomes a finished trial of participant 'sim'."""

from __future__ import annotations

import functools
import importlib.metadata
import json
import logging
import subprocess
from collections.abc import Mapping
from datetime import UTC, datetime, timedelta
from pathlib import Path
from typing import Any

from app.storage.store import SIM_PARTICIPANT, Store

log = logging.getLogger(__name__)

SUMMARY_KEYS = ("seed", "outcome", "time_s", "final_gap", "opponent", "controller")
"""Keys every trial summary must carry."""


@functools.cache
def current_code_version() -> str:
    """The running code's version: the racelab package version and, in a git checkout, the commit."""
    try:
        version = importlib.metadata.version("racelab")
    except importlib.metadata.PackageNotFoundError:
        version = "unknown"
    root = Path(__file__).resolve().parents[2]
    try:
        done = subprocess.run(
            ["git", "-C", str(root), "describe", "--always", "--dirty", "--abbrev=12"],
            capture_output=True,
            text=True,
            timeout=5,
            check=False,
        )
    except (OSError, subprocess.SubprocessError):
        return version
    commit = done.stdout.strip()
    return f"{version}+{commit}" if done.returncode == 0 and commit else version


class StudySink:
    """Stores a simulated study: a ``studies`` row and one finished 'sim' trial per summary.

    path: the SQLite file (shared safely with a running server: open trials are left alone).
    plan: a ``StudyPlan`` (``settings.to_dict()``, ``seed``, ``trials``; ``opponents``,
    ``controllers`` and ``tasks()`` when present).
    """

    def __init__(self, path: Path, plan: Any, *, code_version: str | None = None):
        self._store = Store(Path(path), abort_running=False)
        self._code_version = code_version if code_version is not None else current_code_version()
        settings = plan.settings.to_dict()
        self._settings_json = json.dumps(settings)
        tasks = list(plan.tasks()) if callable(getattr(plan, "tasks", None)) else None
        self._task_index = {tuple(task): i for i, task in enumerate(tasks)} if tasks is not None else {}
        self.expected: int | None = len(tasks) if tasks is not None else None
        """Trials the plan holds [-], None if the plan cannot tell."""
        self.added = 0
        """Summaries handed to ``add`` so far [-]."""
        config = {
            "opponents": list(getattr(plan, "opponents", ())),
            "controllers": list(getattr(plan, "controllers", ())),
            "trials": plan.trials,
            "seed": plan.seed,
            "settings": settings,
            "code_version": self._code_version,
        }
        try:
            self._store.ensure_sim_participant()
            self.study_id: int = self._store.create_study(config)
        except BaseException:
            self._store.close()
            raise
        log.info("storing study %d in %s", self.study_id, path)

    @property
    def store(self) -> Store:
        """The Store the study is written to (for reads)."""
        return self._store

    def add(self, summary: Mapping[str, Any]) -> None:
        """Queue a trial summary (seed, outcome, time_s [s], final_gap [m], mpc...) as a finished trial."""
        missing = [key for key in SUMMARY_KEYS if key not in summary]
        if missing:
            raise ValueError(f"trial summary lacks {missing}")
        finished = datetime.now(UTC)
        wall_s = summary.get("wall_s")
        started = finished - timedelta(seconds=float(wall_s or 0.0))
        self._store.queue_study_trial(
            {
                "participant_id": SIM_PARTICIPANT,
                "study_id": self.study_id,
                "plan_index": self._task_index.get(
                    (summary["opponent"], summary["controller"], summary["seed"])
                ),
                "practice": False,
                "controller": summary["controller"],
                "opponent_kind": summary["opponent"],
                "seed": summary["seed"],
                "code_version": self._code_version,
                "input_source": "simulated",
                "status": "finished",
                "outcome": summary["outcome"],
                "time_s": summary["time_s"],
                "final_gap": summary["final_gap"],
                "steps": summary.get("steps"),
                "mpc": summary.get("mpc"),
                "decision_mean_s": summary.get("decision_mean_s"),
                "decision_max_s": summary.get("decision_max_s"),
                "decision_count": summary.get("decisions"),
                "wall_s": wall_s,
                "wall_contact_ticks": summary.get("wall_contact_steps"),
                "started_at": started.isoformat(timespec="milliseconds"),
                "finished_at": finished.isoformat(timespec="milliseconds"),
            },
            settings_json=self._settings_json,
        )
        self.added += 1

    def close(self) -> None:
        """Write everything queued, mark the study 'finished' (all planned trials) or 'incomplete', close."""
        if self._store.closed:
            return
        complete = self.expected is None or self.added >= self.expected
        status = "finished" if complete else "incomplete"
        try:
            self._store.end_study(self.study_id, status)
        finally:
            self._store.close()
        log.info("study %d %s: %d trial(s) stored", self.study_id, status, self.added)

    def __enter__(self) -> StudySink:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

"""Simulated studies: ``/api/studies`` (stored studies, launch one in the background, its jobs'
progress, cancel)."""

from __future__ import annotations

import os

from fastapi import APIRouter, HTTPException
from pydantic import Field, field_validator

from app.race.players import EGO_CONTROLLERS, ControllerName, OpponentName
from app.race.study import StudyPlan
from app.server.bodies import StrictBody
from app.server.dashboard_live import racing_sessions
from app.server.dashboard_services import Services
from app.server.deps import Experimenter, RowId, State
from app.server.study_jobs import JobBusy
from controllers.config import SettingsError

router = APIRouter(prefix="/api/studies", tags=["studies"])


Opponent = OpponentName


Controller = ControllerName


class NewStudy(StrictBody):
    """A simulated study: each opponent x controller, ``trials`` seeds from ``seed``."""

    opponents: list[Opponent] = Field(min_length=1, max_length=5)
    controllers: list[Controller] = Field(
        ["conventional", "mixed"], min_length=1, max_length=len(EGO_CONTROLLERS)
    )
    trials: int = Field(20, ge=1, le=1000)
    seed: int = Field(0, ge=0, le=2**31 - 1)
    workers: int = Field(1, ge=1, le=max(1, os.cpu_count() or 1))
    set: list[str] = Field([], max_length=50, description="setting overrides, as racelab study --set")
    while_racing: bool = Field(
        False, description="start even while participants race (their tick lateness will suffer)"
    )

    @field_validator("opponents", "controllers")
    @classmethod
    def _unique(cls, values: list[str]) -> list[str]:
        if len(set(values)) != len(values):
            raise ValueError("each name may appear only once")
        return values


@router.get("")
def list_studies(state: State, _: Experimenter) -> list[dict]:
    """Every stored simulated study with its number of stored trials."""
    counts: dict[int, int] = {}
    for trial in state.store.list_trials(participant_id="sim"):
        if trial.get("study_id") is not None:
            counts[trial["study_id"]] = counts.get(trial["study_id"], 0) + 1
    return [{**study, "stored_trials": counts.get(study["id"], 0)} for study in state.store.list_studies()]


@router.post("", status_code=202)
def launch_study(body: NewStudy, state: State, services: Services, _: Experimenter) -> dict:
    """Start a simulated study in the background; poll ``/api/studies/jobs/{id}`` for progress."""
    try:
        settings = state.sessions.settings.with_overrides(body.set)
        plan = StudyPlan(
            opponents=tuple(body.opponents),
            controllers=tuple(body.controllers),
            trials=body.trials,
            seed=body.seed,
            settings=settings,
        )
    except (SettingsError, ValueError) as error:
        raise HTTPException(422, str(error)) from None
    racing = racing_sessions(state.sessions.sessions)
    if racing and not body.while_racing:
        raise HTTPException(
            409,
            f"{len(racing)} participant(s) racing now ({', '.join(racing)}): a study on {body.workers} "
            f"worker process(es) shares this machine's {os.cpu_count() or 1} cores and raises their tick "
            "lateness; send while_racing=true to start it anyway",
        )
    try:
        job = services.jobs.launch(plan, workers=body.workers)
    except JobBusy as error:
        raise HTTPException(409, str(error)) from None
    return job.to_dict()


@router.get("/jobs")
def list_jobs(services: Services, _: Experimenter) -> list[dict]:
    """Every study launched since the server started, with its progress."""
    return [job.to_dict() for job in services.jobs.list()]


@router.get("/jobs/{job_id}")
def get_job(job_id: RowId, services: Services, _: Experimenter) -> dict:
    """One study job's progress: status, done of total, elapsed and estimated time left [s]."""
    job = services.jobs.get(job_id)
    if job is None:
        raise HTTPException(404, f"no study job {job_id}")
    return job.to_dict()


@router.post("/jobs/{job_id}/cancel")
def cancel_job(job_id: RowId, services: Services, _: Experimenter) -> dict:
    """Stop a running study after the trials in progress (what finished stays stored)."""
    job = services.jobs.cancel(job_id)
    if job is None:
        raise HTTPException(404, f"no study job {job_id}")
    return job.to_dict()

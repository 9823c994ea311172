"""The experimenter dashboard's HTTP endpoints: results, trial telemetry and replays, studies, export.

Thin routers over ``app.race.results``, ``app.race.telemetry``, ``app.viz.replay``,
``app.server.study_jobs`` and ``app.storage.export``; every endpoint needs the experimenter
token. The router's lifespan owns the background services (study jobs, the replay recorder).
"""

from __future__ import annotations

import logging
import os
import socket
import tempfile
import threading
from collections import OrderedDict
from collections.abc import AsyncIterator
from contextlib import asynccontextmanager
from datetime import datetime
from pathlib import Path
from typing import Annotated, Any

from fastapi import APIRouter, Depends, FastAPI, HTTPException, Query, Request, Response
from fastapi.responses import FileResponse
from pydantic import Field, field_validator
from starlette.background import BackgroundTask

from app.questionnaires.results import questionnaire_results
from app.race.human_measures import step_and_size, study_measures, trial_measures
from app.race.players import CONTROLLERS, EGO_CONTROLLERS, ControllerName, OpponentName
from app.race.results import results
from app.race.study import StudyPlan
from app.race.telemetry import Recomputer, can_recompute
from app.server.bodies import ID_PATTERN, StrictBody
from app.server.dashboard_live import LATENESS_TARGET_MS, live_answer, racing_sessions
from app.server.dashboard_trials import TrialFilter, search_trials
from app.server.deps import SQLITE_MAX_INT, Experimenter, RowId, State
from app.server.study_jobs import JobBusy, StudyJobs
from app.storage.export import (
    QUALITY_TABLE,
    ExportError,
    check_format,
    check_tables,
    export_to_zip,
    open_readonly,
    single_files,
    write_dictionary,
    write_quality,
    write_table,
)
from app.study.analysis import primary_result
from controllers.config import SettingsError

log = logging.getLogger(__name__)

REPLAY_CACHE_SIZE = 16
"""Recordings of ended trials kept in memory [-]."""

VISER_MEDIA_TYPE = "application/octet-stream"
"""Media type of a ``.viser`` recording."""
EXPORT_ROWS_HEADER = "X-RaceLab-Export-Rows"
"""Header of an export zip: rows written per table, as ``table=count,...``."""
EXPORT_FILES_HEADER = "X-RaceLab-Export-Files"
"""Header of an export zip: the files in it, comma-separated."""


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


@asynccontextmanager
async def lifespan(app: FastAPI) -> AsyncIterator[None]:
    """Start the dashboard's services after the app's own start-up; stop them first."""
    services = DashboardServices(app.state.racelab.store.path)
    app.state.dashboard = services
    try:
        yield
    finally:
        services.close()


router = APIRouter(lifespan=lifespan)


def get_services(request: Request) -> DashboardServices:
    """The dashboard's services."""
    return request.app.state.dashboard


Services = Annotated[DashboardServices, Depends(get_services)]


Opponent = OpponentName
Controller = ControllerName
NAME_PATTERN = r"^[A-Za-z0-9_:.-]{1,64}$"
TRIALS_SHOWN = 300
"""Trials the list shows at most (the newest that match) [-]."""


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


# ---------------------------------------------------------------------------------- server and live
def public_url(config: Any) -> str:
    """The base URL of join links: ``--public-url``, else http(s)://HOST:PORT as the server listens.

    A wildcard host (0.0.0.0, ::) is replaced by this machine's host name.
    """
    if config.public_url:
        return config.public_url.rstrip("/")
    host = config.host if config.host not in ("0.0.0.0", "::", "") else socket.gethostname()
    if ":" in host:
        host = f"[{host}]"
    return f"{config.scheme}://{host}:{config.port}"


@router.get("/api/dashboard/server")
def server_info(state: State, _: Experimenter) -> dict:
    """public_url (base of join links), every ego controller and the ones a participant's plan
    alternates by default (the paper's two), the tick lateness targets [ms], the cores, the
    consent text (name, SHA-256, unfilled placeholders) and the export's single files."""
    consent = state.consent
    return {
        "public_url": public_url(state.config),
        "consent": {
            "name": consent.name,
            "sha256": consent.sha256,
            "placeholders": list(consent.placeholders),
        },
        "export_files": single_files(),
        "controllers": list(EGO_CONTROLLERS),
        "default_controllers": list(CONTROLLERS),
        "lateness_target_ms": LATENESS_TARGET_MS,
        "cpu_count": os.cpu_count() or 1,
        "protocol": protocol_summary(state),
    }


def protocol_summary(state) -> dict | None:
    """The protocol the server runs (``--protocol``): its stored version and its design, or None."""
    protocol = state.protocol
    if protocol is None:
        return None
    version = state.store.protocol(state.protocol_version["version"])  # frozen_at as it is now
    registration = protocol.self_registration
    return {
        **{k: version[k] for k in ("version", "name", "source", "sha256", "created_at", "frozen_at")},
        "design": protocol.model_dump(mode="json", exclude={"instructions"}),
        "self_registration_path": f"/join/{registration.study_code}?pid=" if registration.enabled else None,
    }


@router.get("/api/protocols")
def list_protocols(state: State, _: Experimenter) -> list[dict]:
    """Every stored protocol version (its canonical text and SHA-256, when created and frozen) and
    the participants whose plans came from it."""
    people = state.store.list_participants()
    return [
        {
            **v,
            "participants": sorted(
                p["id"] for p in people if (p["plan"] or {}).get("protocol_version") == v["version"]
            ),
        }
        for v in state.store.protocols()
    ]


def running_job(services: DashboardServices) -> dict | None:
    """The running simulated study's job, if any."""
    running = [job.to_dict() for job in services.jobs.list() if job.status == "running"]
    return running[-1] if running else None


@router.get("/api/dashboard/live")
def live(state: State, services: Services, _: Experimenter) -> dict:
    """Every live session's card (the race now, or the next trial and the last outcome), and the
    running simulated study, if any."""
    return live_answer(state, running_job(services))


# ---------------------------------------------------------------------------------- results
@router.get("/api/settings")
def get_settings(state: State, _: Experimenter) -> dict:
    """The server's algorithm settings (``racelab settings`` plus its --set overrides), by section."""
    return state.sessions.settings.to_dict()


@router.get("/api/results")
def get_results(
    state: State,
    _: Experimenter,
    study_id: Annotated[int | None, Query(ge=1, le=SQLITE_MAX_INT)] = None,
    include_pilots: bool | None = None,
) -> dict:
    """Blocking rates per participant and controller, the study chart, the paired comparisons, the
    participant-level analysis of the human trials, and the questionnaires' items by controller
    (``questionnaires``: ``app.questionnaires.results``).

    study_id: count only that study's simulated trials (human trials always count). Trials of
    withdrawn participants, practice and unfinished trials, and trials that fail the exclusion
    rules recorded with them never count, pilots' only with ``include_pilots=1`` (default: the
    protocol's ``pilots``, else left out): ``excluded`` counts them; ``quality`` lists each human
    trial's data quality, ``rules`` the rules (recorded, and in force for trials from now on);
    ``protocol``: the server's protocol version and its primary test; ``human_measures``: how the
    participants raced (``app.race.human_measures``).
    """
    if study_id is not None and state.store.get_study(study_id) is None:
        raise HTTPException(404, f"no study {study_id}")
    store = state.store
    people = store.list_participants()
    trials = store.list_trials()
    protocol = state.protocol
    if include_pilots is None:
        include_pilots = protocol is not None and protocol.pilots == "included"
    data = results(trials, study_id=study_id, participants=people, include_pilots=include_pilots)
    data["rules"]["in_force"] = state.sessions.options.rules.model_dump()  # for trials from now on
    data["questionnaires"] = questionnaire_results(store.list_answers(), store.list_questionnaires(), people)
    out = [item["trial_id"] for item in data["excluded"]["by_trial"]]
    data["human_measures"] = study_measures(trials, out, store.tick_positions)
    if protocol is not None and state.protocol_version is not None:
        version = store.protocol(state.protocol_version["version"])  # frozen_at as it is now
        data["protocol"] = primary_result(protocol, version, data["participant_analysis"])
    return data


# ---------------------------------------------------------------------------------- trials
@router.get("/api/dashboard/trials")
def find_trials(
    state: State,
    _: Experimenter,
    participant_id: Annotated[str | None, Query(pattern=ID_PATTERN)] = None,
    study_id: Annotated[int | None, Query(ge=1, le=SQLITE_MAX_INT)] = None,
    controller: Annotated[str | None, Query(pattern=NAME_PATTERN)] = None,
    opponent: Annotated[str | None, Query(pattern=NAME_PATTERN)] = None,
    outcome: Annotated[
        str | None, Query(pattern="^(blocked|collision|overtaken|aborted|invalid|running)$")
    ] = None,
    started_from: Annotated[datetime | None, Query(description="ISO-8601 with zone")] = None,
    started_before: Annotated[datetime | None, Query(description="ISO-8601 with zone")] = None,
) -> dict:
    """The newest matching trials (at most 300, without settings), how many match, the filters' choices.

    outcome: an outcome, or the status aborted / running; started_from <= started_at < started_before.
    """
    for moment in (started_from, started_before):
        if moment is not None and moment.tzinfo is None:
            raise HTTPException(422, "started_from / started_before need a time zone (e.g. ...Z or +01:00)")
    chosen = TrialFilter(
        participant_id, study_id, controller, opponent, outcome, started_from, started_before
    )
    return search_trials(state.store.path, chosen, limit=TRIALS_SHOWN)


def _trial_or_404(state: Any, trial_id: int) -> dict:
    trial = state.store.get_trial(trial_id)
    if trial is None:
        raise HTTPException(404, f"no trial {trial_id}")
    return trial


def _telemetry(state: Any, services: DashboardServices, trial: dict) -> dict:
    """Stored ticks and decisions, or (simulated trials without them) a deterministic re-run."""
    ticks, decisions = state.store.ticks(trial["id"]), state.store.decisions(trial["id"])
    if ticks or not can_recompute(trial):
        return {"source": "stored", "reproduced": None, "ticks": ticks, "decisions": decisions}
    rerun = services.recomputer.recompute(trial)
    return {
        "source": "recomputed",
        "reproduced": rerun.reproduced,
        "ticks": rerun.ticks,
        "decisions": rerun.decisions,
    }


@router.get("/api/trials/{trial_id}/telemetry")
def trial_telemetry(trial_id: RowId, state: State, services: Services, _: Experimenter) -> dict:
    """The trial with its ticks and decisions: stored, or re-run for a simulated trial (``source``).

    reproduced: for a re-run, whether it gave the stored outcome, time and final gap.
    """
    trial = _trial_or_404(state, trial_id)
    telemetry = _telemetry(state, services, trial)
    measures = trial_measures(telemetry["ticks"], *step_and_size(trial.get("settings")))
    return {"trial": trial, **telemetry, "measures": measures}


@router.get(
    "/api/trials/{trial_id}/replay.viser",
    response_class=Response,
    responses={200: {"content": {VISER_MEDIA_TYPE: {}}, "description": "a Viser scene recording"}},
)
def trial_replay(trial_id: RowId, state: State, services: Services, _: Experimenter) -> Response:
    """The trial as a Viser recording; play it with ``/viser-client/?playbackPath=<its URL>``."""
    trial = _trial_or_404(state, trial_id)
    key = (trial_id, trial["status"], trial.get("steps"), trial.get("finished_at"))
    data = services.cached(key) if trial["status"] != "running" else None
    if data is None:
        telemetry = _telemetry(state, services, trial)
        if not telemetry["ticks"]:
            raise HTTPException(409, f"trial {trial_id} has no telemetry to replay yet")
        data = services.recorder().record(trial, telemetry["ticks"], telemetry["decisions"])
        if trial["status"] != "running":
            services.keep(key, data)
    return Response(
        data,
        media_type=VISER_MEDIA_TYPE,
        headers={"Content-Disposition": f'inline; filename="trial-{trial_id}.viser"'},
    )


# ---------------------------------------------------------------------------------- studies
@router.get("/api/studies")
def list_studies(state: State, _: Experimenter) -> list[dict]:
    """Every stored simulated study with its number of stored trials."""
    counts: dict[int, int] = {}
    for trial in state.store.list_trials(participant_id="sim"):
        if trial.get("study_id") is not None:
            counts[trial["study_id"]] = counts.get(trial["study_id"], 0) + 1
    return [{**study, "stored_trials": counts.get(study["id"], 0)} for study in state.store.list_studies()]


@router.post("/api/studies", status_code=202)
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


@router.get("/api/studies/jobs")
def list_jobs(services: Services, _: Experimenter) -> list[dict]:
    """Every study launched since the server started, with its progress."""
    return [job.to_dict() for job in services.jobs.list()]


@router.get("/api/studies/jobs/{job_id}")
def get_job(job_id: RowId, services: Services, _: Experimenter) -> dict:
    """One study job's progress: status, done of total, elapsed and estimated time left [s]."""
    job = services.jobs.get(job_id)
    if job is None:
        raise HTTPException(404, f"no study job {job_id}")
    return job.to_dict()


@router.post("/api/studies/jobs/{job_id}/cancel")
def cancel_job(job_id: RowId, services: Services, _: Experimenter) -> dict:
    """Stop a running study after the trials in progress (what finished stays stored)."""
    job = services.jobs.cancel(job_id)
    if job is None:
        raise HTTPException(404, f"no study job {job_id}")
    return job.to_dict()


# ---------------------------------------------------------------------------------- export
def _temporary(suffix: str) -> Path:
    handle, name = tempfile.mkstemp(prefix="racelab-export-", suffix=suffix)
    os.close(handle)
    return Path(name)


def _file(path: Path, filename: str, media_type: str) -> FileResponse:
    return FileResponse(
        path, media_type=media_type, filename=filename, background=BackgroundTask(path.unlink)
    )


@router.get(
    "/api/export",
    response_class=FileResponse,
    responses={200: {"content": {"application/zip": {}}, "description": "a zip of the export"}},
)
def export_zip(
    state: State,
    _: Experimenter,
    fmt: Annotated[str, Query(alias="format", max_length=10)] = "csv",
    tables: Annotated[str | None, Query(max_length=200, description="comma-separated tables")] = None,
) -> FileResponse:
    """A zip of every exported table in ``format`` (csv or json), the data dictionary and export_info.json."""
    chosen = [t.strip() for t in tables.split(",") if t.strip()] if tables is not None else None
    path = _temporary(".zip")
    try:
        with path.open("wb") as target:
            summary = export_to_zip(state.store.path, target, fmt=fmt, tables=chosen)
    except ExportError as error:
        path.unlink()
        raise HTTPException(422, str(error)) from None
    response = _file(path, f"racelab-export-{fmt}.zip", "application/zip")
    response.headers[EXPORT_ROWS_HEADER] = ",".join(f"{t}={n}" for t, n in summary.rows.items())
    response.headers[EXPORT_FILES_HEADER] = ",".join(summary.files)
    return response


@router.get(
    "/api/export/{name}",
    response_class=FileResponse,
    responses={
        200: {"content": {"text/csv": {}, "application/json": {}}, "description": "one exported file"}
    },
)
def export_one(name: str, state: State, _: Experimenter) -> FileResponse:
    """One file of the export (``single_files``): ``<table>.csv|json``, ``trial_quality.csv|json``
    or ``data_dictionary.csv|json``."""
    stem, _dot, fmt = name.rpartition(".")
    try:
        check_format(fmt)
        if stem not in ("data_dictionary", QUALITY_TABLE):
            check_tables([stem])
    except ExportError as error:
        raise HTTPException(404, f"{error}; files: {', '.join(single_files())}") from None
    path = _temporary(f".{fmt}")
    rows = None
    with path.open("w", newline="", encoding="utf-8") as handle:
        if stem == "data_dictionary":
            write_dictionary(fmt, handle)
        else:
            conn = open_readonly(state.store.path)
            try:
                if stem == QUALITY_TABLE:
                    rows = write_quality(conn, fmt, handle)
                else:
                    rows = write_table(conn, stem, fmt, handle)
            finally:
                conn.close()
    media = "text/csv; charset=utf-8" if fmt == "csv" else "application/json"
    response = _file(path, name, media)
    if rows is not None:
        response.headers[EXPORT_ROWS_HEADER] = f"{stem}={rows}"
    return response

"""The dashboard's own views: ``/api/dashboard`` (the server's facts, the Live cards, the filtered
trial list; the Live cards' push socket is ``dashboard_push.py``)."""

from __future__ import annotations

import os
import socket
from datetime import datetime
from typing import Annotated, Any

from fastapi import APIRouter, HTTPException, Query

from app.race.export import (
    single_files,
)
from app.race.players import CONTROLLERS, EGO_CONTROLLERS
from app.server.bodies import ID_PATTERN
from app.server.dashboard_live import LATENESS_TARGET_MS, live_answer
from app.server.dashboard_services import Services, running_job
from app.server.dashboard_trials import TrialFilter, search_trials
from app.server.deps import SQLITE_MAX_INT, Experimenter, State

router = APIRouter(prefix="/api/dashboard", tags=["dashboard"])


NAME_PATTERN = r"^[A-Za-z0-9_:.-]{1,64}$"


TRIALS_SHOWN = 300
"""Trials the list shows at most (the newest that match) [-]."""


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


@router.get("/server")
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


@router.get("/live")
def live(state: State, services: Services, _: Experimenter) -> dict:
    """Every live session's card (the race now, or the next trial and the last outcome), and the
    running simulated study, if any."""
    return live_answer(state, running_job(services))


@router.get("/trials")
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

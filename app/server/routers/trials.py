"""Stored trials: ``/api/trials`` (list, one with its ticks, telemetry stored or re-run, a Viser replay)."""

from __future__ import annotations

from typing import Annotated, Any

from fastapi import APIRouter, HTTPException, Query, Response

from app.race.human_measures import step_and_size, trial_measures
from app.race.telemetry import can_recompute
from app.server.bodies import ID_PATTERN
from app.server.dashboard_services import DashboardServices, Services
from app.server.deps import Experimenter, RowId, State

router = APIRouter(prefix="/api/trials", tags=["trials"])


VISER_MEDIA_TYPE = "application/octet-stream"
"""Media type of a ``.viser`` recording."""


@router.get("")
def list_trials(
    state: State,
    _: Experimenter,
    participant_id: Annotated[str | None, Query(pattern=ID_PATTERN)] = None,
    status: Annotated[str | None, Query(pattern="^(running|finished|aborted|invalid)$")] = None,
) -> list[dict]:
    """Stored trials, optionally of one participant or one status."""
    return state.store.list_trials(participant_id=participant_id, status=status)


@router.get("/{trial_id}")
def get_trial(trial_id: RowId, state: State, _: Experimenter) -> dict:
    """One trial with its ticks and decisions."""
    trial = state.store.get_trial(trial_id)
    if trial is None:
        raise HTTPException(404, f"no trial {trial_id}")
    return {**trial, "ticks": state.store.ticks(trial_id), "decisions": state.store.decisions(trial_id)}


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


@router.get("/{trial_id}/telemetry")
def trial_telemetry(trial_id: RowId, state: State, services: Services, _: Experimenter) -> dict:
    """The trial with its ticks and decisions: stored, or re-run for a simulated trial (``source``).

    reproduced: for a re-run, whether it gave the stored outcome, time and final gap.
    """
    trial = _trial_or_404(state, trial_id)
    telemetry = _telemetry(state, services, trial)
    measures = trial_measures(telemetry["ticks"], *step_and_size(trial.get("settings")))
    return {"trial": trial, **telemetry, "measures": measures}


@router.get(
    "/{trial_id}/replay.viser",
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

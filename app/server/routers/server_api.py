"""What the server runs with: ``/api/settings`` (its algorithm settings), ``/api/protocols`` (the
stored protocol versions), ``/api/store`` (the database writer's figures) and ``/api/results``
(the analysis of what is stored)."""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, HTTPException, Query

from app.questionnaires.results import questionnaire_results
from app.race.human_measures import study_measures
from app.race.results import results
from app.server.deps import SQLITE_MAX_INT, Experimenter, State
from app.study.analysis import primary_result

router = APIRouter(prefix="/api", tags=["server"])


@router.get("/settings")
def get_settings(state: State, _: Experimenter) -> dict:
    """The server's algorithm settings (``racelab settings`` plus its --set overrides), by section."""
    return state.sessions.settings.to_dict()


@router.get("/protocols")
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


@router.get("/store")
def store_health(state: State, _: Experimenter) -> dict:
    """The database writer: telemetry rows held in memory (now and at most), written, dropped, lock
    retries and the longest lock wait [s] (``app.storage.writer.WriterStats``)."""
    return state.store.writer_stats()


@router.get("/results")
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

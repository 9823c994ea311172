"""StudySink: simulated trial summaries become finished trials of participant 'sim' in a study."""

from __future__ import annotations

from types import SimpleNamespace

import pytest

from app.storage.store import SIM_PARTICIPANT, Store
from app.storage.study_sink import StudySink, current_code_version

SETTINGS = {"mixing": {"pc_lim": 1.0}, "sim": {"dt": 0.2}}


def _plan(trials: int = 2):
    opponents, controllers = ("level1", "random"), ("mixed",)
    return SimpleNamespace(
        opponents=opponents,
        controllers=controllers,
        trials=trials,
        seed=3,
        settings=SimpleNamespace(to_dict=lambda: SETTINGS),
        tasks=lambda: [(o, c, 3 + i) for o in opponents for c in controllers for i in range(trials)],
    )


def _summary(opponent: str, seed: int, outcome: str = "blocked") -> dict:
    return {
        "seed": seed,
        "outcome": outcome,
        "time_s": 60.0,
        "steps": 300,
        "final_gap": 0.8,
        "decision_mean_s": 4e-5,
        "decision_max_s": 1e-4,
        "decisions": 60,
        "mpc": {
            "ego": {"solves": 300, "failures": 0, "fallback_shift": 0, "fallback_stop": 0},
            "opponent": {"solves": 300, "failures": 2, "fallback_shift": 2, "fallback_stop": 0},
        },
        "wall_s": 0.05,
        "wall_contact_steps": 7,
        "opponent": opponent,
        "controller": "mixed",
    }


def test_summaries_become_sim_trials(db_path):
    sink = StudySink(db_path, _plan(), code_version="0.1.0+abc")
    summaries = [_summary("random", 4, "overtaken"), _summary("level1", 3), _summary("level1", 4)]
    for summary in summaries:
        sink.add(summary)
    sink.add(_summary("random", 3, "collision"))
    sink.close()
    sink.close()

    with Store(db_path) as store:
        sim = store.get_participant(SIM_PARTICIPANT)
        assert (sim["notes"], sim["input_source"]) == ("simulated studies", "simulated")
        assert sim["plan"]["trials"] == [] and sim["plan"]["first"] is None
        (study,) = store.list_studies()
        assert study["status"] == "finished" and study["finished_at"] is not None
        assert study["config"] == {
            "opponents": ["level1", "random"],
            "controllers": ["mixed"],
            "trials": 2,
            "seed": 3,
            "settings": SETTINGS,
            "code_version": "0.1.0+abc",
        }
        trials = store.list_trials(SIM_PARTICIPANT, study_id=study["id"])
        assert len(trials) == 4 and all(t["status"] == "finished" for t in trials)
        first = trials[0]
        assert {k: first[k] for k in first if not k.endswith("_at")} == {
            "id": first["id"],
            "participant_id": "sim",
            "study_id": study["id"],
            "plan_index": 3,  # (random, mixed, seed 4) in the plan's task order
            "practice": 0,
            "controller": "mixed",
            "opponent_kind": "random",
            "seed": 4,
            "settings": SETTINGS,
            "code_version": "0.1.0+abc",
            "input_source": "simulated",
            "status": "finished",
            "outcome": "overtaken",
            "time_s": 60.0,
            "final_gap": 0.8,
            "steps": 300,
            "lateness_p50_s": None,
            "lateness_p99_s": None,
            "lateness_max_s": None,
            "input_health": None,
            "mpc": summaries[0]["mpc"],
            "decision_mean_s": 4e-5,
            "decision_max_s": 1e-4,
            "decision_count": 60,
            "wall_s": 0.05,
            "abort_reason": None,
            "wall_contact_ticks": 7,
        }
        assert [t["outcome"] for t in trials] == ["overtaken", "blocked", "blocked", "collision"]
        assert [t["plan_index"] for t in trials] == [3, 0, 1, 2]


def test_a_short_study_is_incomplete_and_studies_accumulate(db_path):
    with StudySink(db_path, _plan(), code_version="x") as sink:
        sink.add(_summary("level1", 3))
    with StudySink(db_path, _plan(trials=1), code_version="x") as sink:
        sink.add(_summary("level1", 3))
        sink.add(_summary("random", 3))
    with Store(db_path) as store:
        assert [s["status"] for s in store.list_studies()] == ["incomplete", "finished"]
        assert len(store.list_trials(SIM_PARTICIPANT)) == 3
        assert [p["id"] for p in store.list_participants()] == ["sim"]


def test_sink_leaves_a_running_human_trial_alone(db_path, plan, trial_args):
    with Store(db_path) as server:
        server.create_participant("P01", plan=plan)
        trial_id = server.start_trial(participant_id="P01", **trial_args)
        with StudySink(db_path, _plan(), code_version="x") as sink:
            sink.add(_summary("level1", 3))
        assert server.get_trial(trial_id)["status"] == "running"
        assert len(server.list_trials(SIM_PARTICIPANT)) == 1


def test_summary_without_required_keys_is_rejected(db_path):
    with StudySink(db_path, _plan(), code_version="x") as sink, pytest.raises(ValueError, match="outcome"):
        sink.add({k: v for k, v in _summary("level1", 3).items() if k != "outcome"})


def test_deleting_sim_removes_its_studies(db_path):
    with StudySink(db_path, _plan(), code_version="x") as sink:
        sink.add(_summary("level1", 3))
    with Store(db_path) as store:
        assert store.delete_participant(SIM_PARTICIPANT).result(timeout=10)
        assert store.list_studies() == [] and store.list_trials() == []


def test_real_study_plan(db_path):
    study = pytest.importorskip("app.race.study")
    plan = study.StudyPlan(opponents=("level1",), controllers=("mixed", "conventional"), trials=1, seed=5)
    with StudySink(db_path, plan) as sink:
        sink.add({**_summary("level1", 5), "controller": "conventional"})
    with Store(db_path) as store:
        (trial,) = store.list_trials(SIM_PARTICIPANT)
        assert trial["settings"] == plan.settings.to_dict()
        assert trial["plan_index"] == 1
        assert trial["code_version"] == current_code_version()

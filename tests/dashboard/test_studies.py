"""Simulated studies launched over the API: progress, the stored trials, cancelling, bad bodies."""

from __future__ import annotations

import json
import sqlite3
import time

import pytest

from app.race.players import Workshop
from app.race.study import run_one
from controllers.config import Settings


def wait_for(http, job_id: int, timeout: float = 120.0) -> dict:
    deadline = time.monotonic() + timeout
    seen = []
    while time.monotonic() < deadline:
        job = http.get(f"/api/studies/jobs/{job_id}").json()
        seen.append(job["done"])
        if job["status"] != "running":
            job["seen"] = seen
            return job
        time.sleep(0.1)
    raise TimeoutError(f"study job {job_id} still running")


def test_a_launched_study_stores_every_trial_as_sim(raced):
    http = raced.http
    body = {
        "opponents": ["level1", "random"],
        "controllers": ["conventional", "mixed"],
        "trials": 3,
        "seed": 7,
    }
    launched = http.post("/api/studies", json=body)
    assert launched.status_code == 202, launched.text
    job = wait_for(http, launched.json()["id"])
    assert job["status"] == "finished" and job["done"] == job["total"] == 12 and job["fraction"] == 1.0
    assert job["seen"] == sorted(job["seen"])  # progress only grows
    conn = sqlite3.connect(raced.server.config.db)
    conn.row_factory = sqlite3.Row
    study = conn.execute("select * from studies where id = ?", (job["study_id"],)).fetchone()
    assert study["status"] == "finished" and study["finished_at"]
    rows = conn.execute("select * from trials where study_id = ? order by id", (job["study_id"],)).fetchall()
    assert len(rows) == 12 and {r["participant_id"] for r in rows} == {"sim"}
    cells = {(r["opponent_kind"], r["controller"], r["seed"]) for r in rows}
    assert cells == {
        (o, c, s) for o in ("level1", "random") for c in ("conventional", "mixed") for s in (7, 8, 9)
    }
    # the stored outcomes are the trials' own: re-run two of them here
    workshop = Workshop(Settings.from_dict(json.loads(rows[0]["settings"])))
    assert workshop.settings.trial.duration_s == raced.server.state.sessions.settings.trial.duration_s
    for row in rows[::5]:
        rerun = run_one(workshop, row["opponent_kind"], row["controller"], row["seed"])
        for key in ("outcome", "steps", "final_gap"):
            assert rerun[key] == row[key], key
    listed = {s["id"]: s for s in http.get("/api/studies").json()}
    assert listed[job["study_id"]]["stored_trials"] == 12
    assert listed[job["study_id"]]["config"]["opponents"] == ["level1", "random"]
    assert any(j["id"] == job["id"] for j in http.get("/api/studies/jobs").json())
    # the study's trials land in the results, alone under its filter
    data = http.get(f"/api/results?study_id={job['study_id']}").json()
    groups = {g["group"]: g for g in data["groups"]}
    assert set(groups) == {"level1", "random", "human", "human p01"}
    for kind in ("level1", "random"):
        for cell in groups[kind]["cells"]:
            mine = [r for r in rows if r["opponent_kind"] == kind and r["controller"] == cell["controller"]]
            assert cell["n"] == 3 and cell["blocking"] == sum(r["outcome"] != "overtaken" for r in mine)
    tests = {t["metric"]: t for t in groups["level1"]["tests"]}
    assert tests["blocking"]["method"] == tests["clean"]["method"] == "mcnemar"
    assert tests["clean"]["pairs"] == 3
    # and each simulated trial's telemetry is re-run on demand, reproducing the stored result
    telemetry = http.get(f"/api/trials/{rows[0]['id']}/telemetry").json()
    assert telemetry["source"] == "recomputed" and telemetry["reproduced"] is True
    assert len(telemetry["ticks"]) == rows[0]["steps"]
    last = telemetry["ticks"][-1]
    assert last["ego_x"] - last["opponent_x"] == pytest.approx(rows[0]["final_gap"], abs=1e-12)
    assert len(telemetry["decisions"]) == rows[0]["decision_count"]
    replay = http.get(f"/api/trials/{rows[0]['id']}/replay.viser")
    assert replay.status_code == 200 and len(replay.content) > 1000


def test_a_cancelled_study_keeps_what_finished(raced):
    http = raced.http
    body = {"opponents": ["level0", "level1", "level2", "random", "greedy"], "trials": 40, "seed": 100}
    job = http.post("/api/studies", json=body).json()
    assert job["total"] == 400
    busy = http.post("/api/studies", json={"opponents": ["level0"], "trials": 1})
    assert busy.status_code == 409 and "already running" in busy.json()["detail"]
    cancelled = http.post(f"/api/studies/jobs/{job['id']}/cancel")
    assert cancelled.status_code == 200
    job = wait_for(http, job["id"])
    assert job["status"] == "cancelled" and job["done"] < 400
    conn = sqlite3.connect(raced.server.config.db)
    status = conn.execute("select status from studies where id = ?", (job["study_id"],)).fetchone()[0]
    stored = conn.execute("select count(*) from trials where study_id = ?", (job["study_id"],)).fetchone()[0]
    assert status == "incomplete" and stored == job["done"]
    assert http.post("/api/studies/jobs/999/cancel").status_code == 404
    assert http.get("/api/studies/jobs/999").status_code == 404


@pytest.mark.parametrize(
    ("body", "message"),
    [
        ({"opponents": ["level7"], "trials": 1}, "opponents.0"),
        ({"opponents": ["human"], "trials": 1}, "opponents.0"),
        ({"opponents": ["level0", "level0"], "trials": 1}, "only once"),
        ({"opponents": [], "trials": 1}, "opponents"),
        ({"opponents": ["level0"], "trials": 0}, "trials"),
        ({"opponents": ["level0"], "controllers": ["fast"]}, "controllers.0"),
        ({"opponents": ["level0"], "workers": 0}, "workers"),
        ({"opponents": ["level0"], "colour": "red"}, "colour"),
        ({"opponents": ["level0"], "set": ["opponent.speed=1"]}, "unknown setting 'opponent.speed'"),
        ({"opponents": ["level0"], "set": ["opponent.v_max=nan"]}, "not a valid float"),
    ],
)
def test_bad_study_bodies_get_one_clear_error(raced, body, message):
    response = raced.http.post("/api/studies", json=body)
    assert response.status_code == 422
    assert message in first_error(response)


def first_error(response) -> str:
    """The error as the dashboard shows it: the detail text, or 'where: what' of the first problem."""
    detail = response.json()["detail"]
    if isinstance(detail, str):
        return detail
    first = detail[0]
    return ".".join(str(p) for p in first["loc"][1:]) + ": " + first["msg"]

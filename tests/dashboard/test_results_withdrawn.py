"""GET /api/results on the raced server: a withdrawn participant's trials are out of every result,
and counted as excluded; the participant-level analysis is in the answer."""

from __future__ import annotations


def store_trials(raced, person: str, plan: dict) -> None:
    """Finish every planned trial of ``person`` straight in the store: conventional blocks, mixed
    is overtaken; then one more trial, aborted."""
    store = raced.server.state.store
    settings = raced.server.state.sessions.settings.to_dict()
    started = dict(opponent_kind="human", settings=settings, code_version="test", input_source="browser")
    for item in plan["trials"]:
        trial_id = store.start_trial(
            participant_id=person,
            plan_index=item["index"],
            practice=item["practice"],
            controller=item["controller"],
            seed=item["seed"],
            **started,
        )
        outcome = "blocked" if item["controller"] == "conventional" else "overtaken"
        store.finish_trial(
            trial_id, outcome=outcome, time_s=20.0, final_gap=1.0, lateness=None, input_health=None, mpc=None
        )
    extra = store.start_trial(
        participant_id=person, plan_index=None, practice=False, controller="mixed", seed=1, **started
    )
    store.abort_trial(extra, "test").result()
    store.flush()


def human_trials_counted(data: dict) -> int:
    return sum(c["n"] for c in next(g for g in data["groups"] if g["group"] == "human")["cells"])


def test_a_withdrawn_participants_trials_leave_the_results(raced):
    http = raced.http
    made = http.post("/api/participants", json={"id": "w01", "practice": 0, "trials_per_controller": 3})
    assert made.status_code == 201, made.text
    store_trials(raced, "w01", made.json()["plan"])
    before = http.get("/api/results").json()
    assert "human w01" in {g["group"] for g in before["groups"]}
    assert {r["participant_id"] for r in before["per_participant"]} >= {"p01", "w01"}
    analysis = before["participant_analysis"][0]
    assert {"p01", "w01"} <= {r["participant_id"] for r in analysis["participants"]}
    assert analysis["pooled"]["note"].startswith("treats every trial as independent")
    aborted = before["excluded"]["not_finished"]["aborted"]

    assert http.patch("/api/participants/w01", json={"status": "withdrawn"}).status_code == 200
    after = http.get("/api/results").json()
    assert after["excluded"]["withdrawn"] == {"participants": ["w01"], "trials": 7}
    assert after["excluded"]["not_finished"].get("aborted", 0) == aborted - 1  # now counted as withdrawn
    assert after["trials"] == before["trials"] - 6
    assert human_trials_counted(after) == human_trials_counted(before) - 6
    assert "human w01" not in {g["group"] for g in after["groups"]}
    assert "w01" not in {r["participant_id"] for r in after["per_participant"]}
    for comparison in after["participant_analysis"]:
        assert "w01" not in {r["participant_id"] for r in comparison["participants"]}
        assert "w01" not in comparison["incomplete"]

"""The export's trial_quality file: every human trial, a withdrawn participant's marked (never left
out), each trial's quality shares and rules, and whether it counts, judged as the results judge."""

from __future__ import annotations

import csv
import json

from app.race.export import export_to_folder
from app.storage.store import Store

STALE = {"stale_ticks": 30, "ticks": 100, "stale_share": 0.3, "max_stale_share": 0.05, "connections": [1, 2]}


def test_trial_quality_marks_withdrawn_trials_and_says_why_each_is_out(tmp_path):
    db = tmp_path / "q.db"
    with Store(db) as store:
        started = dict(opponent_kind="human", settings={}, code_version="t", input_source="browser", seed=1)
        ids = {}
        for person, status in (("p01", "done"), ("w01", "withdrawn")):
            store.create_participant(person, plan={})
            for name, practice, invalid in (
                ("practice", True, False),
                ("measured", False, False),
                ("stale", False, True),
            ):
                trial = store.start_trial(
                    participant_id=person, plan_index=0, practice=practice, controller="mixed", **started
                )
                store.finish_trial(
                    trial,
                    outcome="blocked",
                    time_s=20.0,
                    final_gap=1.0,
                    lateness=None,
                    input_health=STALE
                    if invalid
                    else {"stale_ticks": 1, "ticks": 100, "stale_share": 0.01, "max_stale_share": 0.05},
                    mpc=None,
                    invalid_reason="stale" if invalid else None,
                )
                ids[(person, name)] = trial
            store.update_participant(person, status=status).result()
        store.ensure_sim_participant()
        store.flush()
    export_to_folder(db, tmp_path, fmt="csv")
    with (tmp_path / "trial_quality.csv").open(newline="", encoding="utf-8") as handle:
        rows = {int(r["trial_id"]): r for r in csv.DictReader(handle)}
    assert len(rows) == 6  # every human trial, the withdrawn participant's too
    want = {
        ("p01", "practice"): ("practice", "0"),
        ("p01", "measured"): ("", "1"),
        ("p01", "stale"): ("invalid", "0"),
        ("w01", "practice"): ("withdrawn", "0"),
        ("w01", "measured"): ("withdrawn", "0"),
        ("w01", "stale"): ("withdrawn", "0"),
    }
    for key, (reason, counts) in want.items():
        row = rows[ids[key]]
        assert (row["excluded_by"], row["counts"]) == (reason, counts), key
        assert row["participant_status"] == ("withdrawn" if key[0] == "w01" else "done")
    stale = rows[ids[("p01", "stale")]]
    assert (
        stale["stale_share"] == "0.3"
        and stale["connections"] == "2"
        and json.loads(stale["failed"]) == ["max_stale_share"]
    )
    assert json.loads(stale["rules"])["max_stale_share"] == 0.05
    export_to_folder(db, tmp_path, fmt="json")
    items = json.loads((tmp_path / "trial_quality.json").read_text())
    assert [i["trial_id"] for i in items] == sorted(ids.values())
    assert next(i for i in items if i["trial_id"] == ids[("p01", "stale")])["failed"] == ["max_stale_share"]

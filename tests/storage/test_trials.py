"""Trials: telemetry in batches, the finish in one transaction, aborts, numpy values."""

from __future__ import annotations

import logging
import sqlite3
import time

import numpy as np
import pytest

from app.storage.schema import COLUMNS
from app.storage.store import BATCH_S, Store

LATENESS = {"p50": 0.0012, "p99": 0.0071, "max": 0.0143}
MPC = {"ego": {"solves": 60, "failures": 1, "fallback_shift": 1, "fallback_stop": 0}}
HEALTH = {"stale_steps": 2, "seq_gaps": 0}


def _stored_tick(trial_id: int, row: dict) -> dict:
    """What a tick row reads back as: every column, bools as 0/1, missing columns NULL."""
    out = {column: None for column in COLUMNS["ticks"]}
    out.update({k: int(v) if isinstance(v, bool) else v for k, v in row.items()}, trial_id=trial_id)
    return out


def _stored_decision(trial_id: int, row: dict) -> dict:
    out = {column: None for column in COLUMNS["decisions"]}
    out.update(row, trial_id=trial_id)
    return out


def _count(store: Store, table: str, trial_id: int) -> int:
    with sqlite3.connect(store.path) as conn:
        return conn.execute(f"SELECT count(*) FROM {table} WHERE trial_id = ?", [trial_id]).fetchone()[0]


def _wait_for(predicate, timeout: float) -> float:
    start = time.monotonic()
    while not predicate():
        if time.monotonic() - start > timeout:
            raise AssertionError(f"not true within {timeout} s")
        time.sleep(0.02)
    return time.monotonic() - start


def test_full_trial_reads_back_exactly(store, participant, trial_args, tick, decision):
    trial_id = store.start_trial(participant_id=participant, **trial_args)
    assert store.get_trial(trial_id)["status"] == "running"
    ticks = [tick(s) for s in range(60)]
    decisions = [decision(s) for s in range(0, 60, 5)]
    for start in range(0, 50, 7):  # uneven chunks across batch boundaries
        store.add_ticks(trial_id, ticks[start : min(start + 7, 50)])
    store.add_decisions(trial_id, decisions[:6])
    store.finish_trial(
        trial_id,
        outcome="blocked",
        time_s=12.0,
        final_gap=0.8,
        lateness=LATENESS,
        input_health=HEALTH,
        mpc=MPC,
        ticks=ticks[50:],
        decisions=decisions[6:],
    ).result(timeout=10)

    assert store.ticks(trial_id) == [_stored_tick(trial_id, r) for r in ticks]
    assert store.decisions(trial_id) == [_stored_decision(trial_id, r) for r in decisions]
    trial = store.get_trial(trial_id)
    expected = {
        "id": trial_id,
        "participant_id": participant,
        "study_id": None,
        "plan_index": 1,
        "practice": 0,
        "controller": "mixed",
        "opponent_kind": "human",
        "seed": 102,
        "settings": trial_args["settings"],
        "code_version": "0.1.0+test",
        "input_source": "browser",
        "status": "finished",
        "outcome": "blocked",
        "time_s": 12.0,
        "final_gap": 0.8,
        "steps": 60,
        "lateness_p50_s": 0.0012,
        "lateness_p99_s": 0.0071,
        "lateness_max_s": 0.0143,
        "input_health": HEALTH,
        "mpc": MPC,
        "decision_mean_s": None,
        "decision_max_s": None,
        "decision_count": 12,
        "wall_s": None,
        "abort_reason": None,
    }
    assert {k: v for k, v in trial.items() if not k.endswith("_at")} == expected
    assert trial["started_at"] <= trial["finished_at"]
    assert trial["finished_at"].endswith("+00:00")
    assert store.list_trials(participant) == [trial]
    assert store.list_trials(status="running") == []


def test_ticks_are_written_by_count_and_by_time(tmp_path, plan, trial_args, tick):
    # by count: with a batch time no test outlasts, a full batch is written all the same
    with Store(tmp_path / "count.sqlite", batch_s=3600.0) as store:
        store.create_participant("P01", plan=plan)
        trial_id = store.start_trial(participant_id="P01", **trial_args)
        store.add_ticks(trial_id, [tick(s) for s in range(25)])
        _wait_for(lambda: _count(store, "ticks", trial_id) == 25, timeout=30)
    # by time: a partial batch is written once BATCH_S has passed since it came (read before it came)
    with Store(tmp_path / "time.sqlite") as store:
        store.create_participant("P01", plan=plan)
        trial_id = store.start_trial(participant_id="P01", **trial_args)
        before = time.monotonic()
        store.add_ticks(trial_id, [tick(0), tick(1)])
        _wait_for(lambda: _count(store, "ticks", trial_id) == 2, timeout=BATCH_S + 30)
        assert time.monotonic() - before >= BATCH_S


def test_finish_is_atomic(store, participant, trial_args, tick, decision):
    trial_id = store.start_trial(participant_id=participant, **trial_args)
    store.add_ticks(trial_id, [tick(s) for s in range(10)])
    store.add_decisions(trial_id, [decision(0)])
    store.flush()
    future = store.finish_trial(
        trial_id,
        outcome="blocked",
        time_s=2.0,
        final_gap=0.5,
        lateness=LATENESS,
        input_health=HEALTH,
        mpc=MPC,
        ticks=[tick(10), tick(11)],  # inserted first ...
        decisions=[decision(5), decision(0)],  # ... then this fails: step 0 is already stored
    )
    with pytest.raises(sqlite3.IntegrityError):
        future.result(timeout=10)
    trial = store.get_trial(trial_id)
    assert trial["status"] == "running" and trial["outcome"] is None and trial["finished_at"] is None
    assert [r["step"] for r in store.ticks(trial_id)] == list(range(10))
    assert [r["step"] for r in store.decisions(trial_id)] == [0]
    # the trial can still be finished properly afterwards
    store.finish_trial(
        trial_id, outcome="overtaken", time_s=2.2, final_gap=-0.1, lateness=None, input_health=None, mpc=None
    ).result(timeout=10)
    assert store.get_trial(trial_id)["steps"] == 10


def test_buffered_ticks_survive_a_failed_finish(store, participant, trial_args, tick):
    trial_id = store.start_trial(participant_id=participant, **trial_args)
    store.add_ticks(trial_id, [tick(0), tick(1)])
    store.add_ticks(trial_id, [tick(1)])  # a duplicate step in the buffer makes the finish fail
    future = store.finish_trial(
        trial_id, outcome="blocked", time_s=1.0, final_gap=0.3, lateness=None, input_health=None, mpc=None
    )
    with pytest.raises(sqlite3.IntegrityError):
        future.result(timeout=10)
    store.flush()  # the buffered rows go in one by one; only the duplicate is lost
    assert [r["step"] for r in store.ticks(trial_id)] == [0, 1]


def test_finish_needs_a_running_trial(store, participant, trial_args):
    trial_id = store.start_trial(participant_id=participant, **trial_args)
    args = {"outcome": "blocked", "time_s": 1.0, "final_gap": 0.1, "lateness": None, "input_health": None}
    store.finish_trial(trial_id, **args, mpc=None).result(timeout=10)
    with pytest.raises(ValueError, match="finished, not running"):
        store.finish_trial(trial_id, **args, mpc=None).result(timeout=10)
    with pytest.raises(KeyError):
        store.finish_trial(9999, **args, mpc=None).result(timeout=10)
    with pytest.raises(ValueError, match="p99"):
        store.finish_trial(trial_id, **{**args, "lateness": {"p50": 0.0, "max": 0.0}}, mpc=None)


def test_abort_trial_keeps_what_was_sent(store, participant, trial_args, tick, decision):
    trial_id = store.start_trial(participant_id=participant, **trial_args)
    store.add_ticks(trial_id, [tick(s) for s in range(4)])
    store.add_decisions(trial_id, [decision(0)])
    assert store.abort_trial(trial_id, "participant pressed stop").result(timeout=10) is True
    trial = store.get_trial(trial_id)
    assert (trial["status"], trial["abort_reason"], trial["steps"], trial["decision_count"]) == (
        "aborted",
        "participant pressed stop",
        4,
        1,
    )
    assert trial["finished_at"] is not None
    assert len(store.ticks(trial_id)) == 4
    assert store.abort_trial(trial_id, "again").result(timeout=10) is False


def test_unfinished_trial_is_aborted_at_next_open(db_path, plan, trial_args, tick):
    with Store(db_path) as store:
        assert store.aborted_at_start == 0
        store.create_participant("P01", plan=plan)
        trial_id = store.start_trial(participant_id="P01", **trial_args)
        store.add_ticks(trial_id, [tick(s) for s in range(7)])
    with Store(db_path) as store:
        assert store.aborted_at_start == 1
        trial = store.get_trial(trial_id)
        assert trial["status"] == "aborted" and trial["steps"] == 7 and "unfinished" in trial["abort_reason"]
        assert trial["finished_at"] is None
    with Store(db_path) as store:
        assert store.aborted_at_start == 0


def test_open_without_abort_leaves_running_trials(db_path, plan, trial_args):
    with Store(db_path) as store:
        store.create_participant("P01", plan=plan)
        trial_id = store.start_trial(participant_id="P01", **trial_args)
    with Store(db_path, abort_running=False) as store:
        assert store.aborted_at_start == 0
        assert store.get_trial(trial_id)["status"] == "running"


def test_numpy_values_are_stored_as_plain_numbers(store, participant, trial_args, decision):
    trial_id = store.start_trial(participant_id=participant, **{**trial_args, "seed": np.int64(7)})
    row = decision(0)
    row.update(
        step=np.int64(0),
        potential=np.float64(0.25),
        belief=np.array([0.1, 0.2, 0.7]),
        predicted=np.zeros((3, 2, 2)),
        estimated_level=np.int64(2),
    )
    store.add_decisions(trial_id, [row])
    store.flush()
    (stored,) = store.decisions(trial_id)
    assert stored["belief"] == [0.1, 0.2, 0.7]
    assert stored["predicted"] == [[[0.0, 0.0]] * 2] * 3
    assert stored["potential"] == 0.25 and stored["estimated_level"] == 2
    assert store.get_trial(trial_id)["seed"] == 7


def test_bad_rows_are_rejected_at_once(store, participant, trial_args, tick):
    trial_id = store.start_trial(participant_id=participant, **trial_args)
    with pytest.raises(ValueError, match="unknown ticks columns"):
        store.add_ticks(trial_id, [{**tick(0), "speed": 1.0}])
    with pytest.raises(ValueError, match="'step'"):
        store.add_ticks(trial_id, [{"t": 0.2}])
    with pytest.raises(ValueError, match="single value"):
        store.add_ticks(trial_id, [{"step": 0, "ego_x": [1.0, 2.0]}])
    with pytest.raises(KeyError):
        store.start_trial(participant_id="nobody", **trial_args)


def test_writes_after_close_are_refused(db_path):
    store = Store(db_path)
    store.close()
    store.close()
    with pytest.raises(RuntimeError, match="closed"):
        store.add_ticks(1, [{"step": 0}])


def test_a_json_value_that_cannot_be_stored_leaves_its_row_with_null_there(
    store, participant, trial_args, decision, caplog
):
    """JSON columns are encoded on the writer thread: a value no JSON can hold is logged and
    stored as NULL; the rest of the row, and the rows around it, are stored."""
    trial_id = store.start_trial(participant_id=participant, **trial_args)
    bad = {**decision(5), "best": [[object(), 1.0]]}
    with caplog.at_level(logging.ERROR, logger="app.storage.store"):
        store.add_decisions(trial_id, [decision(0), bad, decision(10)])
        store.flush()
    stored = store.decisions(trial_id)
    assert [d["step"] for d in stored] == [0, 5, 10]
    assert stored[1]["best"] is None and stored[1]["mixed"] == decision(5)["mixed"]
    assert stored[0]["best"] == decision(0)["best"]
    assert any("decisions.best" in r.getMessage() for r in caplog.records)

"""Participants: id rules, updates, plans, and a delete that removes exactly one participant's data."""

from __future__ import annotations

import re
import sqlite3

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from app.storage.store import Store, validate_participant_id

TABLES = ("participants", "plans", "trials", "ticks", "decisions")


def _counts(store: Store) -> dict[str, int]:
    with sqlite3.connect(store.path) as conn:
        return {t: conn.execute(f"SELECT count(*) FROM {t}").fetchone()[0] for t in TABLES}


def _populate(
    store: Store, participant_id: str, plan: dict, trial_args: dict, tick, decision, *, trials: int
):
    store.create_participant(participant_id, plan=plan)
    for _ in range(trials):
        trial_id = store.start_trial(participant_id=participant_id, **trial_args)
        store.add_ticks(trial_id, [tick(s) for s in range(8)])
        store.add_decisions(trial_id, [decision(0), decision(5)])
        store.finish_trial(
            trial_id, outcome="blocked", time_s=1.6, final_gap=0.4, lateness=None, input_health=None, mpc=None
        )
    store.flush()


@pytest.mark.parametrize(
    ("bad", "problem"),
    [
        ("", "1-64 characters"),
        ("x" * 65, "1-64 characters"),
        ("a b", "may contain only"),
        ("P1/..", "may contain only"),
        ("é", "may contain only"),
        ("sim", "reserved"),
    ],
)
def test_invalid_ids_are_rejected(store, plan, bad, problem):
    with pytest.raises(ValueError, match=problem):
        store.create_participant(bad, plan=plan)
    assert store.list_participants() == []


@settings(max_examples=200, deadline=None)
@given(st.text(max_size=70))
def test_id_rule(text):
    ok = re.fullmatch(r"[A-Za-z0-9_-]{1,64}", text, flags=re.ASCII) is not None and text != "sim"
    if ok:
        assert validate_participant_id(text) == text
    else:
        with pytest.raises(ValueError):
            validate_participant_id(text)


def test_duplicate_id_is_rejected(store, plan):
    store.create_participant("P01", plan=plan)
    with pytest.raises(ValueError, match="already exists"):
        store.create_participant("P01", plan=plan)


def test_participant_and_plan_read_back(store, plan):
    store.create_participant("P-07_b", plan=plan, notes="left-handed", input_source="pygame:logitech_g29")
    person = store.get_participant("P-07_b")
    stored_plan = person.pop("plan")
    assert {k: v for k, v in person.items() if not k.endswith("_at")} == {
        "id": "P-07_b",
        "status": "new",
        "notes": "left-handed",
        "input_source": "pygame:logitech_g29",
        "consent": None,
        "calibration": None,
        "plan_position": 0,
        "pilot": False,
        "registered_via": None,
    }
    assert person["created_at"] == person["updated_at"]
    assert {k: v for k, v in stored_plan.items() if k != "created_at"} == plan  # booleans stay booleans
    assert store.get_plan("P-07_b") == stored_plan
    assert store.get_participant("nobody") is None and store.get_plan("nobody") is None


def test_malformed_plans_are_rejected(store):
    with pytest.raises(ValueError, match="unknown plan keys"):
        store.create_participant("P01", plan={"order": []})
    with pytest.raises(ValueError, match="plan trial 0"):
        store.create_participant("P01", plan={"trials": [{"index": 0}]})
    assert store.get_participant("P01") is None


def test_update_participant(store, plan):
    store.create_participant("P01", plan=plan)
    before = store.get_participant("P01")
    calibration = {"throttle_rest": 0.02, "throttle_pressed": 0.97, "invert_steering": False}
    consent = {"given": True, "form": "v2"}
    store.update_participant(
        "P01",
        status="active",
        calibration=calibration,
        consent=consent,
        plan_position=2,
        input_source="pygame",
    ).result(timeout=10)
    after = store.get_participant("P01")
    assert (
        after["status"],
        after["calibration"],
        after["consent"],
        after["plan_position"],
        after["input_source"],
    ) == (
        "active",
        calibration,
        consent,
        2,
        "pygame",
    )
    assert after["notes"] == "" and after["updated_at"] >= before["updated_at"]
    with pytest.raises(ValueError, match="token_hash"):
        store.update_participant("P01", token_hash="x")
    with pytest.raises(ValueError, match="plan_position"):
        store.update_participant("P01", plan_position=-1)
    with pytest.raises(KeyError):
        store.update_participant("nobody", notes="?").result(timeout=10)


def test_list_participants(store, plan):
    for pid in ("b", "a", "c"):
        store.create_participant(pid, plan=plan)
    people = store.list_participants()
    assert sorted(p["id"] for p in people) == ["a", "b", "c"]
    assert all(p["plan"]["trials"] == plan["trials"] for p in people)


def test_delete_removes_that_participant_only(store, plan, trial_args, tick, decision):
    _populate(store, "keep", plan, trial_args, tick, decision, trials=2)
    before = _counts(store)
    _populate(store, "drop", plan, trial_args, tick, decision, trials=3)
    assert _counts(store) == {
        "participants": before["participants"] + 1,
        "plans": before["plans"] + 1,
        "trials": before["trials"] + 3,
        "ticks": before["ticks"] + 24,
        "decisions": before["decisions"] + 6,
    }
    kept = [(t, store.ticks(t["id"]), store.decisions(t["id"])) for t in store.list_trials("keep")]
    assert store.delete_participant("drop").result(timeout=10) is True
    assert _counts(store) == before
    assert [(t, store.ticks(t["id"]), store.decisions(t["id"])) for t in store.list_trials("keep")] == kept
    assert store.list_trials("drop") == []
    assert store.delete_participant("drop").result(timeout=10) is False
    with pytest.raises(ValueError):
        store.delete_participant("../x")


def test_delete_during_a_trial_drops_its_buffered_telemetry(store, plan, trial_args, tick):
    store.create_participant("P01", plan=plan)
    trial_id = store.start_trial(participant_id="P01", **trial_args)
    store.add_ticks(trial_id, [tick(0), tick(1)])  # still buffered
    store.delete_participant("P01").result(timeout=10)
    store.flush()
    assert _counts(store) == dict.fromkeys(TABLES, 0)

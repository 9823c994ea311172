"""racelab analyse on a database the Store wrote: the one-person case by participant, JSON,
withdrawn participants left out, and one clear line (exit 2) for a missing or broken database."""

from __future__ import annotations

import json
import sqlite3

import pytest

from app.storage.store import Store
from app.study.plans import make_plan
from tests.support.cli import racelab

PEOPLE = 10
PAIRS = 20


def outcome(person: int, controller: str, seed_rank: int) -> str:
    """p00 blocks every mixed trial and none of the conventional ones; the rest race both alike."""
    if person == 0:
        return "blocked" if controller == "mixed" else "overtaken"
    return "blocked" if (seed_rank * 7 + person) % 10 < 7 else "overtaken"


@pytest.fixture(scope="module")
def study_db(tmp_path_factory):
    """10 participants x 20 paired seeds, their plans as the server makes them, plus a withdrawn one
    (who favours conventional); p05's practice trial aborted."""
    path = tmp_path_factory.mktemp("analyse") / "study.db"
    store = Store(path)
    try:
        for number in range(PEOPLE + 1):
            person = f"p{number:02d}" if number < PEOPLE else "w01"
            plan = make_plan(number, practice=1, trials_per_controller=PAIRS, seed=number)
            store.create_participant(person, plan=plan)
            seeds = sorted({item["seed"] for item in plan["trials"] if not item["practice"]})
            for item in plan["trials"]:
                trial_id = store.start_trial(
                    participant_id=person,
                    plan_index=item["index"],
                    practice=item["practice"],
                    controller=item["controller"],
                    opponent_kind="human",
                    seed=item["seed"],
                    settings={},
                    code_version="test",
                    input_source="browser",
                )
                if item["practice"] and person == "p05":  # aborted: counted once, as aborted
                    store.abort_trial(trial_id, "test").result()
                    continue
                if person == "w01":
                    result = "overtaken" if item["controller"] == "mixed" else "blocked"
                elif item["practice"]:
                    result = "overtaken"
                else:
                    result = outcome(number, item["controller"], seeds.index(item["seed"]))
                store.finish_trial(
                    trial_id,
                    outcome=result,
                    time_s=20.0,
                    final_gap=1.0,
                    lateness=None,
                    input_health=None,
                    mpc=None,
                )
        store.update_participant("w01", status="withdrawn").result()
        store.flush()
    finally:
        store.close()
    return path


def test_analyse_prints_the_participant_level_tests_beside_the_pooled_one(capsys, study_db):
    code, out, err = racelab(capsys, "analyse", "--db", str(study_db))
    assert code == 0, err
    head = out.splitlines()[0]
    # w01's 41 trials (one practice), p05's aborted one, and every participant's practice trial are left out
    assert head.endswith(
        "10 human participant(s); excluded 51 trial(s): 41 of withdrawn participant(s) w01; 1 aborted; 9 practice"
    )
    blocking = out.split("\n\n")[1]
    assert blocking.startswith("blocking rate, conventional vs mixed: 10 participant(s)")
    assert "  p00  " in blocking and "0.0 % (0/20)" in blocking and "100.0 % (20/20)" in blocking
    assert "w01" not in out.split("\n", 1)[1]  # named as excluded only
    assert "Wilcoxon signed-rank (exact): n 1 (9 zero), p 1.0000" in blocking
    assert "sign test (exact): 1 up, 0 down (9 zero), p 1.0000" in blocking
    assert (
        "GEE logistic on controller + plan_index, by participant (exchangeable, bias-reduced, t 7 df)"
        in blocking
    )
    # pooled exact McNemar on 200 pairs: 20 discordant, all one way: 2 / 2^20
    assert "pooled McNemar exact, 200 trial pairs, TREATS TRIALS AS INDEPENDENT: p 1.91e-06" in blocking


def test_analyse_json_holds_the_same_comparisons(capsys, study_db):
    code, out, _ = racelab(capsys, "analyse", "--db", str(study_db), "--json")
    assert code == 0
    data = json.loads(out)
    assert data["participants"] == [f"p{n:02d}" for n in range(PEOPLE)]
    assert data["excluded"]["withdrawn"] == {"participants": ["w01"], "trials": 41}
    assert data["rules"] == {"applied": "recorded", "in_force": None, "recorded": []}  # no quality records
    blocking = data["comparisons"][0]
    assert (blocking["metric"], blocking["first"], blocking["second"]) == (
        "blocking",
        "conventional",
        "mixed",
    )
    tests = {t["method"]: t for t in blocking["tests"]}
    assert tests["sign_test"]["p_value"] == 1.0 and tests["wilcoxon_signed_rank"]["p_value"] == 1.0
    assert tests["gee_logistic"]["p_value"] > 0.05 and tests["gee_logistic"]["participants"] == 10
    assert blocking["pooled"]["p_value"] == pytest.approx(2 / 2**20)


def test_a_missing_or_broken_database_is_one_line_and_exit_2(capsys, tmp_path):
    code, out, err = racelab(capsys, "analyse", "--db", str(tmp_path / "none.db"))
    assert code == 2 and out == "" and len(err.splitlines()) == 1 and "no database" in err
    junk = tmp_path / "junk.db"
    junk.write_bytes(b"this is not SQLite at all" * 100)
    code, _, err = racelab(capsys, "analyse", "--db", str(junk))
    assert code == 2 and err.startswith("racelab analyse: error: ") and len(err.splitlines()) == 1
    assert "cannot be read as a database" in err
    other = tmp_path / "other.db"
    sqlite3.connect(other).execute("create table x (a)").connection.close()
    code, _, err = racelab(capsys, "analyse", "--db", str(other))
    assert code == 2 and "is not a RaceLab database (no table participants)" in err


def test_a_database_without_human_trials_says_there_is_nothing_to_compare(capsys, tmp_path):
    Store(tmp_path / "empty.db").close()
    code, out, _ = racelab(capsys, "analyse", "--db", str(tmp_path / "empty.db"))
    assert code == 0 and "nothing to compare" in out and "excluded 0 trial(s)" in out

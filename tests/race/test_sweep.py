"""Sweeps: the grid, paired seeds, the journal's resume, SQLite cells, rates and paired tests."""

from __future__ import annotations

import json
import re
import sqlite3

import pytest

from app.race.executors import InlineExecutor, ProcessExecutor
from app.race.players import Workshop
from app.race.runner import run_one
from app.race.study import StudyPlan, summarise
from app.race.sweep import (
    SweepError,
    SweepPlan,
    format_table,
    journal_path,
    mpc_fallbacks,
    paired_test,
    parse_axis,
    rates,
    run_sweep,
)
from controllers.config import Settings


def test_grid_axes_parse_ranges_inclusively_and_lists():
    assert parse_axis("opponent.v_max=0.60:0.63:0.01") == ("opponent.v_max", ("0.60", "0.61", "0.62", "0.63"))
    assert parse_axis("mixing.pc_lim=0.1,0.2") == ("mixing.pc_lim", ("0.1", "0.2"))
    assert parse_axis("trajectory.library=3x3,5x5")[1] == ("3x3", "5x5")
    for bad in (
        "opponent.v_max",
        "nope.x=1,2",
        "opponent.v_max=0.7:0.6:0.01",
        "opponent.v_max=1:2:0",
        "a.b=1:x:1",
    ):
        with pytest.raises(SweepError):
            parse_axis(bad)
    plan = SweepPlan(
        axes=(parse_axis("opponent.v_max=0.6,abc"),), opponents=("level0",), controllers=("mixed",), trials=1
    )
    with pytest.raises(SweepError, match="opponent.v_max"):
        plan.cells()


def test_rates_and_paired_test_by_hand():
    cell = [{"seed": s, "outcome": o} for s, o in enumerate(["blocked", "collision", "overtaken", "blocked"])]
    row = rates(cell)
    assert (row["blocked"], row["collision"], row["overtaken"]) == (2, 1, 1)
    assert row["blocking_rate"] == 0.75 and row["clean_rate"] == 0.5 and row["overtake_rate"] == 0.25
    assert 0 < row["clean_low"] < 0.5 < row["clean_high"] < 1
    other = [{"seed": s, "outcome": "blocked"} for s in range(4)]
    test = paired_test(cell, other, ("blocked",))
    # seeds 1 and 2 blocked only by the second: 2 discordant pairs one way, p = 2 * (1/2)^2
    assert test == {"pairs": 4, "only_first": 0, "only_second": 2, "p_value": pytest.approx(0.5)}


def _table_row(point: dict, controller: str, values: dict, paired: dict | None = None) -> dict:
    row = {"point": point, "opponent": "greedy", "controller": controller, "trials": 200}
    for name, (rate, low, high) in values.items():
        row |= {f"{name}_rate": rate, f"{name}_low": low, f"{name}_high": high}
    return row | (paired or {})


def test_the_sweep_table_reads_back_and_its_columns_line_up():
    values = {
        "blocking": (1.0, 0.981, 1.0),
        "clean": (0.955, 0.918, 0.976),
        "collision": (0.0, 0.0, 0.019),
        "overtake": (0.045, 0.024, 0.082),
    }
    paired = {"clean_paired": {"p_value": 0.0078125}, "blocking_paired": {"p_value": 1.0}}
    rows = [
        _table_row({"opponent.v_max": "0.6"}, "mixed", values),
        _table_row({"opponent.v_max": "0.61", "mixing.pc_lim": "0.2"}, "safe", values, paired),
    ]
    header, rule, *lines = format_table(rows).splitlines()
    assert rule == "-" * len(header) and len(lines) == 2
    assert header.split() == [
        "point", "opponent", "controller", "n", "blocking", "clean", "collision", "overtake", "p", "clean", "p", "block",
    ]  # fmt: skip
    assert lines[1].split() == [
        "opponent.v_max=0.61,", "mixing.pc_lim=0.2", "greedy", "safe", "200",
        "100.0%", "[98.1%,100.0%]", "95.5%", "[91.8%,", "97.6%]", "0.0%", "[", "0.0%,", "1.9%]",
        "4.5%", "[", "2.4%,", "8.2%]", "0.00781", "1",
    ]  # fmt: skip
    assert lines[0].split()[:2] == ["opponent.v_max=0.6", "greedy"] and lines[0].split()[-1] == "8.2%]"
    # every column of a line starts (left-aligned names) or ends (right-aligned numbers) under its name
    starts = {"opponent": "greedy", "controller": "safe"}
    ends = {"n": "200", "blocking": "100.0%]", "clean": "97.6%]", "collision": "1.9%]", "overtake": "8.2%]"}
    ends |= {"p clean": "0.00781", "p block": "1"}
    for line in lines:
        assert len(line) == len(header)
    line = lines[1]
    for name, value in starts.items():
        assert line.index(f" {value} ") + 1 == header.index(f" {name} ") + 1, name
    position = 0
    for name, value in ends.items():
        end = re.compile(rf"(?<!\S){re.escape(name)}(?!\S)").search(header, position).end()
        assert line[:end].endswith(value) and line[end : end + 1] in ("", " "), name
        position = end


def test_a_table_without_swept_settings_or_rows():
    values = {name: (0.5, 0.1, 0.9) for name in ("blocking", "clean", "collision", "overtake")}
    header, _, line = format_table([_table_row({}, "mixed", values)]).splitlines()
    # the point column is "-", 5 wide (the width of its name)
    assert header.startswith("point opponent controller ") and line.startswith("-     greedy   mixed ")
    assert format_table([]).splitlines() == [header, "-" * len(header)]


def _summary(seed: int, ego_failures: int, stops: int = 0) -> dict:
    counters = {
        "solves": 300,
        "failures": ego_failures,
        "fallback_shift": ego_failures - stops,
        "fallback_stop": stops,
    }
    quiet = {"solves": 300, "failures": 0, "fallback_shift": 0, "fallback_stop": 0}
    return {"seed": seed, "outcome": "blocked", "mpc": {"ego": counters, "opponent": quiet}}


def test_mpc_fallbacks_are_counted_per_cell_and_flagged_under_the_table():
    cell = [_summary(0, 0), _summary(1, 4, 1), _summary(2, 2)]
    assert mpc_fallbacks(cell) == {
        "ego": {"solves": 900, "failures": 6, "fallback_stop": 1, "trials": 2},
        "opponent": {"solves": 900, "failures": 0, "fallback_stop": 0, "trials": 0},
    }
    base = {"opponent": "greedy", "controller": "safe", "trials": 3, **rates(cell)}
    rows = [
        {**base, "point": {"opponent.v_max": "0.61"}, "mpc": mpc_fallbacks(cell)},
        {**base, "point": {"opponent.v_max": "0.62"}, "mpc": mpc_fallbacks([_summary(0, 9), _summary(1, 0)])},
        {**base, "point": {"opponent.v_max": "0.63"}, "mpc": mpc_fallbacks([_summary(0, 0)])},
    ]
    footer = format_table(rows).splitlines()[-1]
    assert footer == (
        "MPC fallbacks (ego): 15 of 1800 solves failed (1 slow-downs) in 3 trials of 2 cells; "
        "most in opponent.v_max=0.62 greedy safe (9)"
    )
    clean = [{**base, "point": {}, "mpc": mpc_fallbacks([_summary(0, 0)])}]
    assert "MPC fallbacks" not in format_table(clean)  # nothing said when every solve converged


def test_mpc_fallbacks_of_the_opponent_alone_and_of_a_driver_without_mpc():
    scripted = {"seed": 0, "outcome": "blocked", "mpc": {"ego": _summary(0, 0)["mpc"]["ego"]}}
    assert mpc_fallbacks([scripted])["opponent"] == {
        "solves": 0,
        "failures": 0,
        "fallback_stop": 0,
        "trials": 0,
    }
    failing = _summary(1, 0)
    failing["mpc"]["opponent"] = {"solves": 300, "failures": 3, "fallback_shift": 3, "fallback_stop": 0}
    base = {"opponent": "level1", "controller": "mixed", "trials": 1, **rates([failing])}
    two_axes = {"opponent.v_max": "0.62", "mixing.pc_lim": "0.1"}
    rows = [{**base, "point": two_axes, "mpc": mpc_fallbacks([failing])}]
    assert format_table(rows).splitlines()[-1] == (
        "MPC fallbacks (opponent): 3 of 300 solves failed (0 slow-downs) in 1 trials of 1 cells; "
        "most in opponent.v_max=0.62, mixing.pc_lim=0.1 level1 mixed (3)"
    )
    no_axes = [{**base, "point": {}, "mpc": mpc_fallbacks([failing])}]
    assert format_table(no_axes).splitlines()[-1].endswith("most in - level1 mixed (3)")


PLAN = SweepPlan(
    axes=(("opponent.v_max", ("0.61", "0.66")),),
    opponents=("level1",),
    controllers=("mixed", "safe"),
    trials=3,
    seed=5,
)


def expected_outcomes() -> dict:
    """Each cell's trials run directly, one by one (independent of the runner and the journal)."""
    out = {}
    for v in ("0.61", "0.66"):
        workshop = Workshop(Settings().with_overrides([f"opponent.v_max={v}"]))
        for controller in ("mixed", "safe"):
            for seed in (5, 6, 7):
                s = run_one(workshop, "level1", controller, seed)
                out[(v, controller, seed)] = (s["outcome"], s["steps"], s["final_gap"])
    return out


def outcomes_of(result: dict) -> dict:
    return {
        (t["point"]["opponent.v_max"], t["controller"], t["seed"]): (t["outcome"], t["steps"], t["final_gap"])
        for t in result["trials"]
    }


@pytest.fixture(scope="module")
def expected():
    return expected_outcomes()


def test_sweep_matches_direct_trials_and_stores_a_study_per_cell(tmp_path, expected):
    out, db = tmp_path / "s.json", tmp_path / "s.db"
    executor = ProcessExecutor(2)
    try:
        result = run_sweep(PLAN, executor, out=out, db=db, chunk=2)
    finally:
        executor.close()
    assert outcomes_of(result) == expected
    assert json.loads(out.read_text())["rows"] == json.loads(json.dumps(result["rows"]))
    safe_fast = next(
        r for r in result["rows"] if r["controller"] == "safe" and r["point"]["opponent.v_max"] == "0.66"
    )
    assert safe_fast["baseline"] == "mixed" and safe_fast["clean_paired"]["pairs"] == 3
    with sqlite3.connect(db) as connection:
        studies = connection.execute(
            "SELECT id, status, json_extract(config, '$.sweep.point') FROM studies ORDER BY id"
        ).fetchall()
        trials = connection.execute("SELECT study_id, controller, seed, outcome FROM trials").fetchall()
    assert len(studies) == 4 and {s[1] for s in studies} == {"finished"}
    assert {json.loads(s[2])["opponent.v_max"] for s in studies} == {"0.61", "0.66"}
    assert len(trials) == 12


def test_an_interrupted_sweep_resumes_from_its_journal(tmp_path, expected):
    out, db = tmp_path / "s.json", tmp_path / "s.db"
    seen = []

    class Interrupt(Exception):
        pass

    def stop_after_five(done: int, total: int) -> None:
        seen.append(done)
        if done == 5:
            raise Interrupt

    with pytest.raises(Interrupt):
        run_sweep(PLAN, InlineExecutor(), out=out, db=db, chunk=2, on_progress=stop_after_five)
    journal = journal_path(out)
    with journal.open("a") as handle:
        handle.write('{"cell": "[[[\\"opponent')  # a line cut short by the interrupt
    ran = []
    result = run_sweep(
        PLAN, InlineExecutor(), out=out, db=db, chunk=2, on_progress=lambda d, t: ran.append(d)
    )
    assert result["config"]["resumed_trials"] == 5 and ran[0] == 5 and ran[-1] == 12
    assert outcomes_of(result) == expected
    with sqlite3.connect(db) as connection:
        assert connection.execute("SELECT count(*) FROM studies").fetchone()[0] == 4  # no cell twice
        assert connection.execute("SELECT count(*) FROM trials").fetchone()[0] == 12
    other = SweepPlan(axes=PLAN.axes, opponents=("level0",), controllers=PLAN.controllers, trials=3, seed=5)
    with pytest.raises(SweepError, match="another sweep"):
        run_sweep(other, InlineExecutor(), out=out)


def test_a_study_table_counts_mpc_solves_and_failures_of_both_robots():
    """The study's row sums what the sweep's fallback lines count, over both robots."""
    plan = StudyPlan(opponents=("level0",), controllers=("safe",), trials=2)
    timing = {"opponent": "level0", "controller": "safe", "decisions": 60, "decision_mean_s": 1e-3}
    trials = [{**_summary(0, 4, stops=1), **timing}, {**_summary(1, 0), **timing}]
    trials[1]["mpc"]["opponent"] = {"solves": 250, "failures": 3, "fallback_shift": 3, "fallback_stop": 0}
    (row,) = summarise(plan, trials)
    assert (row["mpc_solves"], row["mpc_failures"]) == (300 + 300 + 300 + 250, 4 + 3)

"""Races against several chasers on the command line: '+' joins the chasers of one race, each
mistake is one line, and the tables report the race and every chaser."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from tests.race.test_multi import BAD_RACES
from tests.support.cli import racelab

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.parametrize(("name", "message"), BAD_RACES)
@pytest.mark.parametrize("command", ["sim", "study", "sweep"])
def test_a_bad_race_is_one_line(capsys, tmp_path, command, name, message):
    args = {
        "sim": ["sim", "--opponent", name],
        "study": ["study", "--opponents", f"level1,{name}", "--trials", "1", "--workers", "1"],
        "sweep": [
            "sweep",
            "--opponents",
            name,
            "--trials",
            "1",
            "--workers",
            "1",
            "--out",
            str(tmp_path / "s.json"),
        ],
    }[command]
    code, out, err = racelab(capsys, *args)
    assert code == 2 and message in err and "Traceback" not in err
    assert len(err.strip().splitlines()) == 1, err
    assert not (tmp_path / "s.json.journal.jsonl").exists()  # nothing ran


def test_sim_of_a_race_names_each_chasers_outcome_and_its_trace_is_documented(capsys, tmp_path):
    trace = tmp_path / "race.jsonl"
    args = ["--opponent", "level1+level2", "--controller", "mixed", "--seed", "2"]
    code, out, err = racelab(capsys, "sim", *args, "--set", "trial.duration_s=6", "--trace", str(trace))
    assert code == 0, err
    lines = out.strip().splitlines()
    assert lines[0].startswith("blocked at 6.0 s, overtaken by 0 of 2, final gap +")
    assert lines[1:] == ["  chaser 1 level1: blocked", "  chaser 2 level2: blocked"]
    readme = (ROOT / "app" / "race" / "README.md").read_text()
    records = [json.loads(line) for line in trace.read_text().splitlines()]
    assert records[0]["opponent"] == "level1+level2"
    decision = next(r for r in records if r["type"] == "decision")
    step = next(r for r in records if r["type"] == "step")
    assert len(decision["rivals"]) == 2 and len(step["chasers"]) == 2
    for line in (decision, step):
        for key in line:
            assert f"`{key}`" in readme, f"trace field {key} is not documented in app/race/README.md"
    code, out, err = racelab(capsys, "sim", *args, "--set", "trial.duration_s=6", "--json")
    summary = json.loads(out)
    assert summary["overtaken_by"] == 0 and [c["kind"] for c in summary["chasers"]] == ["level1", "level2"]


def test_a_study_of_races_prints_the_race_and_every_chaser_beside_the_unchanged_table(capsys, tmp_path):
    out_file = tmp_path / "study.json"
    code, out, err = racelab(
        capsys,
        "study",
        "--opponents",
        "level1,level1+level2",
        "--controllers",
        "mixed",
        "--trials",
        "2",
        "--workers",
        "1",
        "--quiet",
        "--set",
        "trial.duration_s=4",
        "--out",
        str(out_file),
    )
    assert code == 0, err
    lines = out.splitlines()
    assert lines[0].split() == [
        "opponent",
        "controller",
        "n",
        "blocking",
        "95%",
        "CI",
        "clean",
        "coll.",
        "overt.",
        "paper",
        "decision",
    ]
    assert lines[2].startswith("level1    mixed           2    100.0%")
    race_header = next(i for i, line in enumerate(lines) if line.startswith("race "))
    assert lines[race_header + 2].split()[:7] == ["level1+level2", "mixed", "2", "100.0%", "100.0%", "0", "0"]
    assert lines[race_header + 3].split()[:5] == ["chaser", "1", "level1", "blocking", "100.0%"]
    assert lines[race_header + 4].split()[:5] == ["chaser", "2", "level2", "blocking", "100.0%"]
    result = json.loads(out_file.read_text())
    race = next(r for r in result["rows"] if r["opponent"] == "level1+level2")
    assert race["race_rates"]["overtaken_by_counts"] == [2, 0, 0]
    assert [c["kind"] for c in race["race_rates"]["chasers"]] == ["level1", "level2"]
    assert "race_rates" not in next(r for r in result["rows"] if r["opponent"] == "level1")


def test_races_are_not_stored_in_a_database_yet(capsys, tmp_path):
    db = tmp_path / "r.db"
    db.write_bytes(b"")
    code, out, err = racelab(
        capsys, "study", "--opponents", "level1+level2", "--trials", "1", "--db", str(db)
    )
    assert code == 2 and "--db stores two-robot trials only" in err and len(err.strip().splitlines()) == 1


def test_bench_takes_two_or_three_opponents(capsys):
    code, out, err = racelab(capsys, "bench", "--opponents", "4")
    assert code == 2 and "argument --opponents: must be an integer in [2, 3], got 4" in err
    code, out, err = racelab(capsys, "bench", "--opponents", "2", "--samples", "4", "--json")
    assert code == 0, err
    report = json.loads(out)
    assert set(report) == {"mixed", "safe"} and set(report["mixed"]) == {"1", "2"}
    assert report["safe"]["2"]["n"] == 12  # 4 states x 3 rounds

"""The command line as a user runs it: outputs, one-line errors for bad input, documentation."""

from __future__ import annotations

import json
import re
import subprocess
import sys
from pathlib import Path

import pytest

from app.cli import build_parser

ROOT = Path(__file__).resolve().parents[1]


def racelab(*args: str, cwd: Path = ROOT) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "app.cli", *args], capture_output=True, text=True, cwd=cwd, timeout=300
    )


def test_sim_prints_outcome_and_writes_a_documented_trace(tmp_path):
    trace = tmp_path / "t.jsonl"
    done = racelab(
        "sim",
        "--opponent",
        "level2",
        "--controller",
        "conventional",
        "--seed",
        "3",
        "--trace",
        str(trace),
        "--json",
    )
    assert done.returncode == 0, done.stderr
    summary = json.loads(done.stdout)
    assert (
        summary["outcome"] in ("blocked", "collision", "overtaken")
        and summary["controller"] == "conventional"
    )
    lines = [json.loads(line) for line in trace.read_text().splitlines()]
    assert lines[0]["type"] == "trial" and lines[0]["settings"]["opponent"]["v_max"] == 0.61
    readme = (ROOT / "app" / "race" / "README.md").read_text()
    for line in (
        next(x for x in lines if x["type"] == "decision"),
        next(x for x in lines if x["type"] == "step"),
    ):
        for key in line:
            assert f"`{key}`" in readme, f"trace field {key} is not documented in app/race/README.md"


def test_the_safe_controllers_trace_says_when_it_gives_way(tmp_path):
    # greedy at 0.63 m/s, seed 30: the safe controller gives way and is overtaken
    trace = tmp_path / "safe.jsonl"
    args = ["--opponent", "greedy", "--seed", "30", "--set", "opponent.v_max=0.63", "--trace", str(trace)]
    done = racelab("sim", "--controller", "safe", *args, "--json")
    assert done.returncode == 0, done.stderr
    assert json.loads(done.stdout)["outcome"] == "overtaken"
    lines = [json.loads(line) for line in trace.read_text().splitlines()]
    steps = [x for x in lines if x["type"] == "step"]
    decisions = [x for x in lines if x["type"] == "decision"]
    giving = [x["ego_giving_way"] for x in steps]
    assert any(giving) and not giving[0]
    first = giving.index(True)
    run = next((i for i in range(first, len(giving)) if not giving[i]), len(giving)) - first
    assert run * 0.2 >= 3.2  # it keeps giving way for longer than its escape takes (escape_s 3 s) ...
    y_min, y_max = 0.65, 2.35
    y = steps[first + 16]["ego"][1]  # ... so 3.2 s in, the ego's centre is at a track edge
    assert min(abs(y - y_min), abs(y - y_max)) < 0.05
    assert all(isinstance(x["clearance"], float) for x in decisions)
    later = [
        x for x in decisions if x["step"] > steps[first]["step"] and x["step"] < steps[first]["step"] + run
    ]
    assert later and all(x["giving_way"] for x in later)  # decisions while it gives way say so
    # the other controllers never give way and have no clearance
    racelab("sim", "--controller", "mixed", *args)
    lines = [json.loads(line) for line in trace.read_text().splitlines()]
    assert not any(x["ego_giving_way"] for x in lines if x["type"] == "step")
    assert all(x["clearance"] is None and not x["giving_way"] for x in lines if x["type"] == "decision")


def test_study_writes_the_promised_json(tmp_path):
    out = tmp_path / "r.json"
    done = racelab(
        "study",
        "--opponents",
        "level0,random",
        "--controllers",
        "mixed",
        "--trials",
        "3",
        "--workers",
        "2",
        "--out",
        str(out),
        "--set",
        "opponent.v_max=0.65",
    )
    assert done.returncode == 0, done.stderr
    result = json.loads(out.read_text())
    assert result["config"]["settings"]["opponent"]["v_max"] == 0.65
    rows = {(r["opponent"], r["controller"]): r for r in result["rows"]}
    assert set(rows) == {("level0", "mixed"), ("random", "mixed")}
    for row in rows.values():
        assert row["trials"] == 3 and row["blocked"] + row["collision"] + row["overtaken"] == 3
        assert row["blocking_rate"] == (row["blocked"] + row["collision"]) / 3
        assert row["ci_low"] <= row["blocking_rate"] <= row["ci_high"]
    assert sorted(t["seed"] for t in result["trials"] if t["opponent"] == "random") == [0, 1, 2]
    assert "blocking" in done.stdout and "paper" in done.stdout


def test_a_study_trial_reruns_identically_with_sim(tmp_path):
    out = tmp_path / "r.json"
    done = racelab(
        "study",
        "--opponents",
        "random",
        "--controllers",
        "mixed",
        "--trials",
        "2",
        "--seed",
        "5",
        "--workers",
        "1",
        "--quiet",
        "--out",
        str(out),
    )
    assert done.returncode == 0, done.stderr
    second = next(t for t in json.loads(out.read_text())["trials"] if t["seed"] == 6)
    sim = json.loads(racelab("sim", "--opponent", "random", "--seed", "6", "--json").stdout)
    assert (sim["outcome"], sim["steps"], sim["final_gap"]) == (
        second["outcome"],
        second["steps"],
        second["final_gap"],
    )


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["sim", "--opponent", "level7"], "unknown opponent 'level7'"),
        (["sim", "--controller", "fast"], "unknown controller 'fast'"),
        (["study", "--trials", "0"], "argument --trials: must be an integer >= 1, got 0"),
        (["sim", "--set", "trial.duration_s=0.1"], "trial.duration_s must be at least one step"),
        (["bench", "--samples", "0"], "argument --samples: must be an integer >= 1, got 0"),
        (["sim", "--seed", "-1"], "argument --seed: must be an integer >= 0, got -1"),
        (["study", "--seed", "-1"], "argument --seed: must be an integer >= 0"),
        (["sim", "--set", "opponent.v_max=0"], "opponent.v_max must be > 0"),
        (["serve", "--countdown", "-1"], "argument --countdown: must be a number in [0, 60], got -1"),
        (["serve", "--port", "70000"], "argument --port: must be an integer in [0, 65535]"),
        (["bench-view", "--view-nice", "20"], "argument --view-nice: must be an integer in [0, 19], got 20"),
        (["token", "--db", "/no/such.db"], "argument --db: no database /no/such.db"),
        (["study", "--trials", "1", "--db", "/no/such.db"], "argument --db: no database /no/such.db"),
        (["replay", "1", "--db", "/no/such.db"], "argument --db: no database /no/such.db"),
        (["sim", "--trace", "/no/such/folder/t.jsonl"], "folder /no/such/folder does not exist"),
        (["study", "--trials", "1", "--out", "/no/such/folder/r.json"], "does not exist"),
        (["sim", "--set", "opponent.speed=1"], "unknown setting 'opponent.speed'"),
        (["sim", "--set", "opponent.v_max=nan"], "not a valid float"),
        (["sim", "--opponent", "scripted:/no/file.csv"], "does not exist"),
        (["sim", "--bogus"], "unrecognized arguments"),
    ],
)
def test_bad_input_is_one_line_without_traceback(args, message):
    done = racelab(*args)
    assert done.returncode == 2
    assert message in done.stderr and "Traceback" not in done.stderr
    assert len(done.stderr.strip().splitlines()) == 1, done.stderr


@pytest.mark.parametrize(
    ("name", "content", "message"),
    [
        ("nan.csv", "t,steering,throttle,brake\n0,0,1,0\n0.2,nan,1,0\n", "NaN"),
        ("short.csv", "t,steering,throttle,brake\n0,0,1\n", "3 fields, expected 4"),
        ("header.csv", "time,steer\n0,0\n", "lacks column"),
        ("bad.json", "{not json", "not valid JSON"),
        ("range.json", json.dumps([{"t": 0, "steering": 4, "throttle": 1, "brake": 0}]), "[-1, 1]"),
        ("words.csv", "t,steering,throttle,brake\n0,left,1,0\n", "not a number"),
    ],
)
def test_malformed_scripts_are_named(tmp_path, name, content, message):
    path = tmp_path / name
    path.write_text(content)
    done = racelab("sim", "--opponent", f"scripted:{path}")
    assert done.returncode == 2 and message in done.stderr and "Traceback" not in done.stderr


def test_scripted_csv_runs(tmp_path):
    path = tmp_path / "s.csv"
    path.write_text("t,steering,throttle,brake\n0,0.3,1,0\n2,0,1,0\n")
    done = racelab("sim", "--opponent", f"scripted:{path}", "--json")
    assert done.returncode == 0, done.stderr
    assert json.loads(done.stdout)["opponent"] == f"scripted:{path}"


def test_every_command_and_option_is_documented_in_the_command_reference():
    reference = (ROOT / "app" / "cli" / "README.md").read_text()
    parser = build_parser()
    sub = next(a for a in parser._actions if a.__class__.__name__ == "_SubParsersAction")
    for name, command in sub.choices.items():
        # the command's own section: from its heading to the next heading
        found = re.search(rf"^### `racelab {name}`\n(.*?)(?=^#|\Z)", reference, flags=re.M | re.S)
        assert found, f"'racelab {name}' has no section in app/cli/README.md"
        for action in command._actions:
            for option in action.option_strings:
                if option.startswith("--") and option != "--help":
                    # the whole option (--set is not documented by --settings-file)
                    documented = re.search(rf"{re.escape(option)}(?![\w-])", found.group(1))
                    assert documented, f"racelab {name} {option} is not in its section of app/cli/README.md"


def test_the_parser_loads_no_plotting_or_statistics_library():
    # `racelab --help` took 3 s when building the parser imported matplotlib and scipy
    probe = (
        "import sys; from app.cli import build_parser; build_parser(); "
        "print(sorted(m for m in ('matplotlib', 'scipy', 'statsmodels') if m in sys.modules))"
    )
    done = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, cwd=ROOT, timeout=60)
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == "[]"


def test_bench_quick_reports_every_promised_key():
    done = racelab("bench", "--quick", "--json")
    assert done.returncode == 0, done.stderr
    report = json.loads(done.stdout)
    for key in (
        "decision_us",
        "decision_numpy_us",
        "ego_decision_us",
        "mpc_us",
        "trial_s",
        "baseline",
        "speedup_trial",
    ):
        assert key in report
    assert report["decision_us"]["median"] > 0 and report["baseline"]["mpc_us"]["median"] > 0
    assert report["mpc_us"]["failures"] == 0


def test_serve_on_a_port_in_use_fails_before_it_makes_a_database(tmp_path):
    import socket

    db = tmp_path / "never.db"
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = taken.getsockname()[1]
        done = racelab("serve", "--no-viser", "--port", str(port), "--db", str(db))
    assert done.returncode == 2 and f"--port {port}: cannot listen" in done.stderr, done.stderr
    assert len(done.stderr.strip().splitlines()) == 1 and not db.exists() and "token" not in done.stdout


def test_study_db_stores_trials_as_participant_sim(tmp_path):
    import sqlite3

    from app.storage.store import Store

    db = tmp_path / "s.db"
    Store(db).close()  # an existing database: a missing one is refused
    done = racelab(
        "study",
        "--opponents",
        "level1",
        "--controllers",
        "mixed",
        "--trials",
        "2",
        "--workers",
        "1",
        "--quiet",
        "--db",
        str(db),
    )
    assert done.returncode == 0, done.stderr
    rows = (
        sqlite3.connect(db)
        .execute("select participant_id, status, seed from trials order by seed")
        .fetchall()
    )
    assert rows == [("sim", "finished", 0), ("sim", "finished", 1)]

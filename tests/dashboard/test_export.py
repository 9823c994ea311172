"""Export round-trip: the exported files, read with csv / json, hold exactly the database's rows."""

from __future__ import annotations

import csv
import io
import json
import sqlite3
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

from app.questionnaires.spec import load_questionnaires

ROOT = Path(__file__).resolve().parents[2]
QUALITY_COLUMNS = [
    "trial_id",
    "participant_id",
    "participant_status",
    "plan_index",
    "controller",
    "practice",
    "status",
    "ticks",
    "stale_share",
    "late_share",
    "hidden_share",
    "unfocused_share",
    "unreported_share",
    "connections",
    "rules",
    "failed",
    "excluded_by",
    "counts",
]
TABLES = (
    "participants",
    "plans",
    "studies",
    "trials",
    "trial_chasers",
    "ticks",
    "decisions",
    "inputs",
    "questionnaires",
    "answers",
    "protocols",
    "instruction_views",
)
SECRET = {"participants": {"token_hash"}}
JSON_COLUMNS = {
    "plans": {"trials", "design"},
    "studies": {"config"},
    "trials": {"settings", "input_health", "mpc"},
    "decisions": {"belief", "best", "fail_safe", "mixed", "predicted", "rivals"},
    "ticks": {"substep_inputs", "chasers"},
    "participants": {"consent", "calibration"},
    "inputs": {"raw"},
    "questionnaires": {"definition"},
}


def racelab(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "app.cli", *args], capture_output=True, text=True, cwd=ROOT, timeout=120
    )


def database(path: Path) -> dict[str, tuple[list[str], list[tuple]]]:
    """Every exported table straight from SQLite: (columns without secrets, rows sorted)."""
    conn = sqlite3.connect(path)
    try:
        out = {}
        for table in TABLES:
            columns = [
                r[1] for r in conn.execute(f"pragma table_info({table})") if r[1] not in SECRET.get(table, ())
            ]
            rows = conn.execute(f"select {', '.join(columns)} from {table}").fetchall()
            out[table] = (columns, sorted(rows, key=repr))
        return out
    finally:
        conn.close()


def as_csv_cells(row: tuple) -> list[str]:
    """How the export promises to write a stored row: '' for NULL, str(value) for numbers, and a
    leading apostrophe before text that starts with = + - @ tab or CR (OWASP)."""
    return [
        ""
        if v is None
        else ("'" + v if isinstance(v, str) and v[:1] in ("=", "+", "-", "@", "\t", "\r") else str(v))
        for v in row
    ]


def read_csv(text: str) -> tuple[list[str], list[list[str]]]:
    rows = list(csv.reader(io.StringIO(text, newline="")))
    return rows[0], rows[1:]


@pytest.fixture
def populated(raced):
    """The raced server's database, with a small stored study too (so every table has rows)."""
    http = raced.http
    if not http.get("/api/studies").json():
        job = http.post("/api/studies", json={"opponents": ["level0"], "trials": 1}).json()
        import time

        while http.get(f"/api/studies/jobs/{job['id']}").json()["status"] == "running":
            time.sleep(0.1)
    store = raced.server.state.store
    if not store.list_answers():  # and an answer to the shipped robot questionnaire
        (robot,) = load_questionnaires("robot")
        definition = robot.questionnaire.definition()
        store.register_questionnaires(
            [
                {
                    "sha256": robot.sha256,
                    "questionnaire_id": "robot_behaviour",
                    "definition": definition,
                    "source": "robot",
                }
            ]
        )
        store.add_answer(
            {
                "participant_id": "p01",
                "questionnaire_id": "robot_behaviour",
                "questionnaire_sha256": robot.sha256,
                "occasion": "after_block",
                "after_index": 0,
                "block": 0,
                "controller": raced.plan["trials"][0]["controller"],
                "practice": False,
                "item_id": "aggressive",
                "kind": "likert",
                "value_number": 3.0,
                "value_text": None,
                "duration_s": 1.5,
            }
        )
    if not store.protocols():  # a protocol version (named like a formula) and a screen p01 was shown
        version = store.store_protocol(name="=export test", source="study.yaml", text='{"a": 1}')
        store.instruction_shown("p01", "start", version["version"], continued=True).result()
    store.flush()
    return raced


def test_cli_csv_export_matches_the_database(populated, tmp_path):
    db = populated.server.config.db
    done = racelab("export", "--db", str(db), "--format", "csv", "--out", str(tmp_path))
    assert done.returncode == 0, done.stderr
    expected = database(db)
    for table in TABLES:
        columns, rows = expected[table]
        header, cells = read_csv((tmp_path / f"{table}.csv").read_text(encoding="utf-8"))
        assert header == columns, table
        assert sorted(cells, key=repr) == sorted((as_csv_cells(r) for r in rows), key=repr), table
        if table != "trial_chasers":  # races against several chasers: tests/server/test_chased_race.py
            assert len(cells) > 0, f"{table} has no rows to compare"
    assert "token_hash" not in (tmp_path / "participants.csv").read_text()
    info = json.loads((tmp_path / "export_info.json").read_text())
    human_trials = sum(1 for r in expected["trials"][1] if r[1] != "sim")
    rows = {t: len(expected[t][1]) for t in TABLES} | {"trial_quality": human_trials}
    assert info["format"] == "csv" and info["rows"] == rows
    assert f"wrote {len(TABLES) + 3} files" in done.stdout


def test_numbers_survive_the_csv_exactly(populated, tmp_path):
    db = populated.server.config.db
    assert racelab("export", "--db", str(db), "--out", str(tmp_path), "--tables", "ticks").returncode == 0
    header, cells = read_csv((tmp_path / "ticks.csv").read_text())
    conn = sqlite3.connect(db)
    stored = conn.execute(
        "select trial_id, step, ego_x, opponent_theta from ticks order by trial_id, step"
    ).fetchall()
    got = [
        (int(r[0]), int(r[1]), float(r[2]), float(r[3]))
        for r in (
            [c[header.index(k)] for k in ("trial_id", "step", "ego_x", "opponent_theta")] for c in cells
        )
    ]
    assert got == stored  # float(str(x)) == x: no digits lost
    assert not (tmp_path / "trials.csv").exists()


def test_json_export_matches_the_database_with_json_columns_parsed(populated, tmp_path):
    db = populated.server.config.db
    done = racelab("export", "--db", str(db), "--format", "json", "--out", str(tmp_path))
    assert done.returncode == 0, done.stderr
    expected = database(db)
    for table in TABLES:
        columns, rows = expected[table]
        items = json.loads((tmp_path / f"{table}.json").read_text())
        assert all(list(item) == columns for item in items), table
        parsed = JSON_COLUMNS.get(table, set())
        want = [
            {
                c: (json.loads(v) if c in parsed and v is not None else v)
                for c, v in zip(columns, row, strict=True)
            }
            for row in rows
        ]
        assert sorted(items, key=repr) == sorted(want, key=repr), table
    dictionary = json.loads((tmp_path / "data_dictionary.json").read_text())
    described = {(d["table"], d["column"]) for d in dictionary}
    quality = {("trial_quality", c) for c in QUALITY_COLUMNS}
    assert described == {(t, c) for t in TABLES for c in expected[t][0]} | quality | {("*", "*")}
    assert "OWASP" in next(d["meaning"] for d in dictionary if d["table"] == "*")
    assert all(d["meaning"] for d in dictionary)


def test_the_page_download_holds_the_same_files(populated, tmp_path):
    db = populated.server.config.db
    assert racelab("export", "--db", str(db), "--out", str(tmp_path)).returncode == 0
    response = populated.http.get("/api/export?format=csv")
    assert response.status_code == 200 and response.headers["content-type"] == "application/zip"
    assert 'filename="racelab-export-csv.zip"' in response.headers["content-disposition"]
    archive = zipfile.ZipFile(io.BytesIO(response.content))
    names = set(archive.namelist())
    assert names == {f"{t}.csv" for t in TABLES} | {
        "trial_quality.csv",
        "data_dictionary.csv",
        "export_info.json",
    }
    for name in names - {"export_info.json"}:
        assert archive.read(name) == (tmp_path / name).read_bytes(), name  # CSV lines end in CRLF
    single = populated.http.get("/api/export/trials.csv")
    assert single.status_code == 200 and single.content == (tmp_path / "trials.csv").read_bytes()
    assert single.headers["content-type"].startswith("text/csv")


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--format", "xml", "--out", "."], "invalid choice: 'xml'"),
        (["--out", "/no/such/folder"], "output folder /no/such/folder does not exist"),
        (["--db", "/no/such.db", "--out", "."], "database /no/such.db does not exist"),
        (["--out", ".", "--tables", "trials,secrets"], "unknown table(s) secrets"),
        (["--db", "README.md", "--out", "."], "file is not a database"),
        ([], "the following arguments are required: --out"),
    ],
)
def test_bad_export_input_is_one_line(args, message, populated):
    if "--db" not in args:
        args = ["--db", str(populated.server.config.db), *args]
    done = racelab("export", *args)
    assert done.returncode == 2, done.stdout
    assert message in done.stderr and "Traceback" not in done.stderr
    assert len(done.stderr.strip().splitlines()) == 1, done.stderr

"""``racelab rehearse`` as a user runs it: a small rehearsal through a real ``racelab serve`` and
its SQLite file, read back with plain SQL; and its one-line errors."""

from __future__ import annotations

import re
import sqlite3
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]

SMALL_PROTOCOL = """\
name: Small rehearsal
controllers: [conventional, mixed]
order: blocked
trials_per_controller: 2
practice: 1
instructions:
  start: "# Welcome"
  before_block: "## Block {block} of {blocks}"
  end: "## Thank you"
"""
"""Two blocks of three trials (one practice, two measured), four instruction screens."""
TRIALS_PER_PARTICIPANT = 6
ANSWERS_PER_PARTICIPANT = 2 * (6 + 4)
"""After each of the two blocks: the NASA-TLX's six sliders and the robot template's four items."""
SECTIONS = (
    "design",
    "protocol",
    "participants",
    "analysis",
    "measures",
    "questionnaires",
    "quality",
    "settings",
)
"""The report's sections, as app/race/README.md lists them."""


def racelab(*args: str, cwd: Path) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "app.cli", *args], capture_output=True, text=True, cwd=cwd, timeout=900
    )


@pytest.fixture(scope="module")
def rehearsed(tmp_path_factory):
    """Three participants, 20 s trials, through the real command."""
    folder = tmp_path_factory.mktemp("rehearsal")
    (folder / "small.yaml").write_text(SMALL_PROTOCOL)
    done = racelab(
        "rehearse",
        "--out",
        "report",
        "--participants",
        "3",
        "--seed",
        "4",
        "--protocol",
        "small.yaml",
        "--set",
        "trial.duration_s=20",
        cwd=folder,
    )
    assert done.returncode == 0, done.stderr
    return folder, done


def rows(db: Path, sql: str, *args) -> list[tuple]:
    connection = sqlite3.connect(db)
    try:
        return connection.execute(sql, args).fetchall()
    finally:
        connection.close()


def test_every_participant_races_the_whole_plan_and_answers_every_questionnaire(rehearsed):
    folder, done = rehearsed
    db = folder / "report" / "rehearsal.db"
    people = rows(db, "SELECT id, status, plan_position FROM participants WHERE id != 'sim' ORDER BY id")
    assert people == [(f"rehearsal0{k}", "done", TRIALS_PER_PARTICIPANT) for k in (1, 2, 3)]
    for pid, *_ in people:
        finished = rows(
            db,
            "SELECT plan_index FROM trials WHERE participant_id = ? AND status = 'finished' ORDER BY plan_index",
            pid,
        )
        assert [i for (i,) in finished] == list(range(TRIALS_PER_PARTICIPANT))
        answers = rows(db, "SELECT questionnaire_id, item_id FROM answers WHERE participant_id = ?", pid)
        assert len(answers) == ANSWERS_PER_PARTICIPANT
        assert {q for q, _ in answers} == {"nasa_tlx", "robot_behaviour"}
        screens = rows(
            db,
            "SELECT screen FROM instruction_views WHERE participant_id = ? AND continued_at IS NOT NULL",
            pid,
        )
        assert sorted(s for (s,) in screens) == ["block-0", "block-1", "end", "start"]  # 0-based blocks
    assert "rehearsed 3 participants: 18 trials, 60 answers" in done.stdout
    assert re.search(r"participant 2/3 rehearsal02 \(skill 0\.\d\d\): trial 6/6 ", done.stderr)


def test_the_report_has_every_section_and_the_shorter_trials(rehearsed):
    folder, _ = rehearsed
    page = (folder / "report" / "report.html").read_text()
    for anchor in SECTIONS:
        assert f'<section id="{anchor}">' in page
    assert "<code>trial.duration_s</code></td><td><code>20.0</code>" in page
    assert "rehearsal01" in page and "How demanding was it?" in page
    assert (
        "the controllers in blocks, each start seed raced once per controller" in page
    )  # the protocol's order


def test_the_better_driver_closes_more_of_the_gap_in_the_stored_ticks(rehearsed):
    folder, _ = rehearsed
    db = folder / "report" / "rehearsal.db"
    skills = {
        pid: float(re.search(r"skill (\d\.\d\d)", notes).group(1))
        for pid, notes in rows(db, "SELECT id, notes FROM participants WHERE id != 'sim'")
    }
    # how far each trial's gap (ego x - opponent x) shrank from the first stored tick to the last [m]
    closed = rows(
        db,
        "SELECT t.participant_id, AVG(first.ego_x - first.opponent_x - (last.ego_x - last.opponent_x)) "
        "FROM trials t "
        "JOIN ticks first ON first.trial_id = t.id AND first.step = "
        "(SELECT MIN(step) FROM ticks WHERE trial_id = t.id) "
        "JOIN ticks last ON last.trial_id = t.id AND last.step = "
        "(SELECT MAX(step) FROM ticks WHERE trial_id = t.id) "
        "WHERE t.status = 'finished' GROUP BY t.participant_id",
    )
    by_skill = sorted((skills[pid], gain) for pid, gain in closed)
    assert len(by_skill) == 3
    (worst_skill, worst), (best_skill, best) = by_skill[0], by_skill[-1]
    assert worst_skill < 1 / 3 and best_skill >= 2 / 3  # one participant in each third of [0, 1]
    assert best > worst + 0.2, by_skill


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--participants", "0"], "argument --participants: must be an integer in [1, 99], got 0"),
        (["--db", "taken.db"], "--db taken.db exists: a rehearsal makes a fresh database"),
        (["--protocol", "bad.yaml"], "protocol file bad.yaml: controllers.0: Input should be"),
        (["--questionnaires", "nasa"], "questionnaire file nasa: no such file"),
        (["--set", "trial.duration_s=0.1"], "trial.duration_s must be at least one step"),
        (["--tick-pause-ms", "nan"], "argument --tick-pause-ms: must be a number in [10, 1000]"),
        (["--out", "report.html"], "--out report.html: give a folder; the report is DIR/report.html"),
    ],
)
def test_a_bad_option_is_one_line_and_touches_no_database(tmp_path, args, message):
    (tmp_path / "bad.yaml").write_text("controllers: [fast]\n")
    taken = tmp_path / "taken.db"
    taken.write_bytes(b"a study's data")
    done = racelab("rehearse", "--out", "out", *args, cwd=tmp_path)  # a second --out wins
    assert done.returncode == 2
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and message in lines[0] and "Traceback" not in done.stderr
    assert taken.read_bytes() == b"a study's data"
    assert not (tmp_path / "out").exists() and not (tmp_path / "report.html").exists()

"""CSV export of text a spreadsheet would run as a formula: written with a leading apostrophe."""

from __future__ import annotations

import csv
import io

from app.race.export import export_to_folder
from app.storage.store import Store

HOSTILE = ['=HYPERLINK("http://x","y")', "=1+1", "+1", "-2", "@SUM(A1)", "\tx", "\rx", "plain", "a=b"]


def read(path) -> str:
    with open(path, newline="", encoding="utf-8") as handle:
        return handle.read()


def test_formula_like_text_is_exported_inert_and_numbers_are_not_touched(tmp_path):
    db = tmp_path / "racelab.db"
    with Store(db) as store:
        for i, notes in enumerate(HOSTILE):
            store.create_participant(f"p{i}", plan={"trials": []}, notes=notes)
        trial = store.start_trial(
            participant_id="p0",
            plan_index=0,
            practice=False,
            controller="mixed",
            opponent_kind="human",
            seed=1,
            settings={},
            code_version="test",
            input_source="browser",
        )
        store.add_ticks(trial, [{"step": 0, "t": 0.2, "steering": -0.75}])
        store.flush()
    out = tmp_path / "out"
    out.mkdir()
    export_to_folder(db, out, fmt="csv", tables=["participants", "ticks"])
    rows = list(csv.DictReader(io.StringIO(read(out / "participants.csv"), newline="")))
    notes = {row["id"]: row["notes"] for row in rows}
    # the rule, restated: a leading = + - @ tab or CR gets an apostrophe before it
    for i, text in enumerate(HOSTILE):
        expected = "'" + text if text[0] in "=+-@\t\r" else text
        assert notes[f"p{i}"] == expected
    tick = next(csv.DictReader(io.StringIO(read(out / "ticks.csv"), newline="")))
    assert tick["steering"] == "-0.75"  # a negative number stays a number
    dictionary = (out / "data_dictionary.csv").read_text()
    assert "OWASP" in dictionary

"""racelab sweep and the backend options of study / sweep, as a user runs them (in this process)."""

from __future__ import annotations

import json
import sys

import pytest

from tests.support.cli import racelab


def test_sweep_prints_the_table_writes_json_and_resumes(tmp_path, capsys):
    out = tmp_path / "sweep.json"
    args = [
        "sweep",
        "--grid",
        "opponent.v_max=0.61,0.62",
        "--opponents",
        "level0",
        "--controllers",
        "conventional,mixed",
        "--trials",
        "2",
        "--workers",
        "1",
        "--quiet",
        "--out",
        str(out),
    ]
    code, printed, err = racelab(capsys, *args)
    assert code == 0, err
    assert "opponent.v_max=0.62 level0   mixed" in printed and "4 cells, 8 trials" in printed
    result = json.loads(out.read_text())
    assert len(result["rows"]) == 4 and len(result["trials"]) == 8
    assert result["rows"][1]["baseline"] == "conventional" and "clean_paired" in result["rows"][1]
    code, printed, err = racelab(capsys, *args)  # everything is journaled: nothing runs again
    assert code == 0 and "8 from the journal" in printed
    assert json.loads(out.read_text())["rows"] == result["rows"]


@pytest.mark.parametrize(
    ("extra", "message"),
    [
        (["--grid", "opponent.v_max=0.7:0.6:0.01"], "START <= STOP"),
        (["--grid", "opponent.vmax=0.6,0.7"], "unknown setting"),
        (["--grid", "trajectory.library=4x4"], "trajectory.library"),
        (["--controllers", "mixed,bold"], "unknown controller"),
        (["--cluster", "remote:3"], "local:N"),
        (["--cluster", "local:2", "--scheduler", "tcp://127.0.0.1:1"], "either"),
        (["--trials", "0"], "--trials"),
    ],
)
def test_bad_sweep_input_is_one_line(tmp_path, capsys, extra, message):
    code, _, err = racelab(capsys, "sweep", "--out", str(tmp_path / "s.json"), "--trials", "1", *extra)
    assert code == 2 and len(err.strip().splitlines()) == 1 and message in err, err
    assert not (tmp_path / "s.json").exists()


def test_without_dask_the_backend_options_name_the_extra(tmp_path, capsys, monkeypatch):
    monkeypatch.setitem(sys.modules, "distributed", None)  # as if the extra were not installed
    for command in ("study", "sweep"):
        code, _, err = racelab(capsys, command, "--out", str(tmp_path / "x.json"), "--cluster", "local:2")
        assert code == 2 and ".[cluster]" in err and len(err.strip().splitlines()) == 1, err

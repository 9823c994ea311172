"""The per-test CPU profiler's table and its one-line errors (tests/support/cpu_profile.py)."""

from __future__ import annotations

import json

from tests.support import cpu_profile


def test_the_table_sums_each_file_and_lists_the_costliest_first():
    records = {
        "tests/a.py::one": (1.5, 2.0),
        "tests/a.py::two": (0.5, 1.0),
        "tests/b.py::one": (4.0, 3.0),
        "tests/c.py::one": (0.25, 5.0),
    }
    lines = cpu_profile.table(records, top=2).splitlines()
    assert lines[1].split() == ["4.0", "3.0", "1", "tests/b.py"]
    assert lines[2].split() == ["2.0", "3.0", "2", "tests/a.py"]
    assert len(lines) == 4  # header, two files, totals: c.py is beyond --top 2
    assert lines[3].split()[:3] == ["6.2", "11.0", "4"]  # 6.25 s printed to one decimal


def test_the_report_reads_every_workers_file_and_names_a_broken_one(tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(cpu_profile, "OUT", tmp_path)
    assert cpu_profile.main([]) == 2
    assert "no records" in capsys.readouterr().err
    (tmp_path / "gw0.json").write_text(json.dumps({"tests/a.py::one": [1.0, 2.0]}))
    (tmp_path / "gw1.json").write_text(json.dumps({"tests/b.py::one": [3.0, 1.0]}))
    assert cpu_profile.main(["--top", "5"]) == 0
    out = capsys.readouterr().out
    assert out.splitlines()[-1].split()[:3] == ["4.0", "3.0", "2"]
    (tmp_path / "gw2.json").write_text("{not json")
    assert cpu_profile.main([]) == 2
    err = capsys.readouterr().err
    assert "gw2.json" in err and "Traceback" not in err

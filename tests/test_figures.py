"""racelab figures from a real study, a real sweep and a re-run trial: SVG and PNG files."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from app.race.executors import InlineExecutor
from app.race.study import StudyPlan, run_study
from app.race.sweep import SweepPlan, run_sweep
from tests.support.cli import racelab


def assert_images(paths: list[Path]) -> None:
    assert paths
    for path in paths:
        data = path.read_bytes()
        if path.suffix == ".png":
            assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 5000
        else:
            assert b"<svg" in data[:2000] and data.rstrip().endswith(b"</svg>")


@pytest.fixture(scope="module")
def sources(tmp_path_factory):
    folder = tmp_path_factory.mktemp("figures")
    study = run_study(
        StudyPlan(("level0", "random"), ("conventional", "mixed"), trials=2), executor=InlineExecutor()
    )
    (folder / "study.json").write_text(json.dumps(study))
    plan = SweepPlan(
        axes=(("opponent.v_max", ("0.61", "0.63")),), opponents=("level0",), controllers=("mixed",), trials=2
    )
    run_sweep(plan, InlineExecutor(), out=folder / "sweep.json")
    return folder


@pytest.mark.parametrize(
    ("args", "expected"),
    [
        (["--study", "study.json"], ["study_result.svg", "study_result.png"]),
        (["--sweep", "sweep.json"], ["sweep_opponent_v_max.svg", "sweep_opponent_v_max.png"]),
        (["--sim", "level1:mixed:2"], ["level1_mixed_2_belief.png", "level1_mixed_2_case.svg"]),
    ],
)
def test_figures_are_written_as_svg_and_png(sources, tmp_path, capsys, args, expected):
    args = [str(sources / a) if a.endswith(".json") else a for a in args]
    code, out, err = racelab(capsys, "figures", *args, "--out", str(tmp_path))
    assert code == 0, err
    written = [Path(line.removeprefix("wrote ")) for line in out.splitlines()]
    assert {p.name for p in written} >= set(expected)
    assert_images(written)


def test_bad_figure_sources_are_one_line_errors(sources, tmp_path, capsys):
    (tmp_path / "bad.json").write_text("{not json")
    for args in (
        ["--study", str(tmp_path / "bad.json"), "--out", str(tmp_path)],
        ["--sweep", str(sources / "study.json"), "--out", str(tmp_path)],  # a study sweeps nothing
        ["--sim", "level1:mixed", "--out", str(tmp_path)],
        ["--study", str(sources / "study.json"), "--out", str(tmp_path / "missing")],
        ["--trial", "3", "--db", str(tmp_path / "none.db"), "--out", str(tmp_path)],
    ):
        code, _, err = racelab(capsys, "figures", *args)
        assert code == 2 and len(err.strip().splitlines()) == 1, (args, err)

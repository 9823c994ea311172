"""racelab figures from a real study, a real sweep and a re-run trial: SVG and PNG files."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from app.figures import plots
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
    journal = sources / "sweep.json.journal.jsonl"
    code, _, err = racelab(capsys, "figures", "--sweep", str(journal), "--out", str(tmp_path))
    assert code == 2 and f"give its JSON, {sources / 'sweep.json'}" in err


def _decision(step: int, x: float) -> dict:
    line = [[x + 0.5 * i, 1.5] for i in range(6)]  # references 2.5 m long from the ego at x
    return {"step": step, "t": step * 0.2, "best": line, "fail_safe": line, "mixed": line, "predicted": []}


def test_the_case_figure_has_a_to_scale_panel_around_each_chosen_decision():
    ticks = [
        {"step": s, "ego_x": 0.12 * s, "ego_y": 1.5, "opponent_x": 0.12 * s - 0.8, "opponent_y": 1.2}
        for s in range(120)
    ]
    decisions = [_decision(s, 0.12 * s) for s in range(0, 120, 5)]
    figure = plots.case_figure(ticks, decisions, at=[2, 20, 99], track=(0.65, 2.35))
    shown = [ax for ax in figure.axes if ax.get_visible()]
    assert len(shown) == 2  # index 99 is not a decision; the grid's spare panel is hidden
    for ax, decision in zip(shown, (decisions[2], decisions[20]), strict=True):
        opponent_x = ticks[decision["step"] - 1]["opponent_x"]  # where it was when the ego decided
        low, high = ax.get_xlim()
        assert low == pytest.approx(opponent_x - 1.0) and high == pytest.approx(
            decision["mixed"][0][0] + 2.5 + 0.3
        )
        assert ax.get_ylim() == pytest.approx((0.5, 2.5))
        assert ax.get_aspect() == 1.0  # metres are metres both ways
        squares = [c for p in ax.patches for c in (p.get_x(), p.get_y())]  # ego, then opponent
        assert squares == pytest.approx([decision["mixed"][0][0] - 0.15, 1.35, opponent_x - 0.15, 1.05])


def test_sweep_curves_of_controllers_with_equal_rates_stay_visible():
    from app.race.sweep import rates

    cell = rates([{"seed": 0, "outcome": "blocked"}, {"seed": 1, "outcome": "overtaken"}])
    rows = [
        {"point": {"opponent.v_max": v}, "opponent": "level0", "controller": c, "trials": 2, **cell}
        for v in ("0.61", "0.62")
        for c in ("safe", "conventional", "mixed")  # the thin one drawn first
    ]
    figure = plots.sweep_figures(rows)["opponent.v_max"]
    lines = [
        line for line in figure.axes[0].get_lines() if line.get_label() in ("conventional", "mixed", "safe")
    ]
    assert sorted(line.get_label() for line in lines) == ["conventional", "mixed", "safe"]
    assert all(list(line.get_ydata()) == [50.0, 50.0] for line in lines)  # one curve, three times
    assert len({line.get_marker() for line in lines}) == 3
    by_width = sorted(lines, key=lambda line: line.get_linewidth(), reverse=True)
    widths = [line.get_linewidth() for line in by_width]
    assert widths[0] > widths[1] > widths[2]
    # each narrower line is drawn above the wider ones, whatever the order of the rows
    assert [line.get_zorder() for line in by_width] == sorted(line.get_zorder() for line in by_width)
    assert by_width[0].get_zorder() < by_width[-1].get_zorder()


def test_the_result_figures_legend_sits_below_the_panels():
    cells = [
        {
            "opponent": "greedy",
            "controller": c,
            "trials": 10,
            "blocked": b,
            "collision": 10 - b,
            "overtaken": 0,
        }
        for c, b in (("conventional", 8), ("mixed", 10))
    ]
    figure = plots.result_figure(cells, paper={("greedy", "mixed"): 1.0})
    figure.canvas.draw()
    assert all(ax.get_legend() is None for ax in figure.axes) and len(figure.legends) == 1
    legend = figure.legends[0].get_window_extent()
    assert all(legend.y1 <= ax.get_window_extent().y0 for ax in figure.axes)  # under every panel
    assert [t.get_text() for t in figure.legends[0].get_texts()] == ["conventional", "mixed", "paper"]


def test_a_sweep_of_one_value_shows_its_interval_as_whiskers():
    from app.race.sweep import rates

    cell = rates([{"seed": s, "outcome": "blocked" if s else "overtaken"} for s in range(4)])
    rows = [
        {
            "point": {"opponent.v_max": "0.61"},
            "opponent": "level0",
            "controller": "mixed",
            "trials": 4,
            **cell,
        }
    ]
    panel = plots.sweep_figures(rows)["opponent.v_max"].axes[0]  # blocking: 3 of 4
    (whiskers,) = panel.containers
    (segment,) = whiskers.lines[2][0].get_segments()
    assert segment[:, 1].tolist() == pytest.approx([cell["blocking_low"] * 100, cell["blocking_high"] * 100])
    assert cell["blocking_low"] < 0.75 < cell["blocking_high"]

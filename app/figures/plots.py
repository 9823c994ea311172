"""Result rows and trial telemetry -> matplotlib figures (the dashboard keeps its own SVG).

Every function takes plain rows (as ``racelab study`` / ``racelab sweep`` write them, or the
``ticks`` / ``decisions`` rows of a stored trial) and returns a ``Figure``; ``save`` writes it as
SVG and PNG. Colours: ego blue, opponent red; best red, fail-safe black, mixed blue (as the paper).
"""

from __future__ import annotations

from collections import defaultdict
from collections.abc import Sequence
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402
from matplotlib.patches import Rectangle  # noqa: E402

from app.race.stats import wilson_interval  # noqa: E402

CONTROLLER_COLORS = {"conventional": "#8c8c8c", "mixed": "#1f5fd6", "safe": "#2a9d4a"}
"""Bar and line colour of each ego controller."""
CONTROLLER_MARKS = {"conventional": ("s", 3.4, 5.0), "mixed": ("o", 2.0, 3.6), "safe": ("^", 0.9, 2.6)}
"""Sweep curves: (marker, line width [pt], marker size [pt]) per controller, widest first, so
controllers with equal rates show as nested lines instead of one hiding the others."""
REFERENCE_COLORS = {"best": "#d62020", "fail_safe": "#141414", "mixed": "#1e5ae6"}
"""The paper's colours of the three references."""
RATES = {
    "blocking": ("blocked", "collision"),
    "clean": ("blocked",),
    "collision": ("collision",),
    "overtake": ("overtaken",),
}
"""Each plotted rate and the outcomes it counts (blocking as the paper counts it)."""


def save(figure: Figure, stem: Path, formats: Sequence[str] = ("svg", "png")) -> list[Path]:
    """Write ``stem.svg`` and ``stem.png`` (150 dpi); returns the paths."""
    paths = []
    for extension in formats:
        path = stem.with_suffix(f".{extension}")
        figure.savefig(path, dpi=150, bbox_inches="tight")
        paths.append(path)
    plt.close(figure)
    return paths


def _rate(row: dict, name: str) -> tuple[float, float, float]:
    n = row["trials"]
    hits = sum(row[o] for o in RATES[name])
    low, high = wilson_interval(hits, n)
    return (hits / n if n else 0.0), low, high


def result_figure(rows: list[dict], *, paper: dict | None = None, title: str = "") -> Figure:
    """The paper's result figure: blocking and clean rate per opponent kind and controller.

    rows: {"opponent", "controller", "trials", "blocked", "collision", "overtaken"} per cell;
    paper: {(opponent, controller): blocking rate} drawn as diamonds. Whiskers: 95 % Wilson.
    """
    opponents = list(dict.fromkeys(r["opponent"] for r in rows))
    controllers = list(dict.fromkeys(r["controller"] for r in rows))
    cell = {(r["opponent"], r["controller"]): r for r in rows}
    figure, axes = plt.subplots(1, 2, figsize=(11, 3.8), sharey=True)
    width = 0.8 / max(len(controllers), 1)
    for ax, name in zip(axes, ("blocking", "clean"), strict=True):
        for j, controller in enumerate(controllers):
            xs, values, errors = [], [], [[], []]
            for i, opponent in enumerate(opponents):
                row = cell.get((opponent, controller))
                if row is None:
                    continue
                value, low, high = _rate(row, name)
                xs.append(i - 0.4 + width * (j + 0.5))
                values.append(value * 100)
                errors[0].append((value - low) * 100)
                errors[1].append((high - value) * 100)
                if paper and name == "blocking" and (opponent, controller) in paper:
                    ax.plot(xs[-1], paper[(opponent, controller)] * 100, "D", color="black", ms=5, zorder=5)
            ax.bar(
                xs,
                values,
                width * 0.92,
                yerr=errors,
                capsize=3,
                label=controller,
                color=CONTROLLER_COLORS.get(controller),
            )
        ax.set_xticks(range(len(opponents)), opponents)
        ax.set_ylim(0, 105)
        ax.set_title(
            f"{name} rate" + (" (blocked + collision)" if name == "blocking" else " (blocked, no collision)")
        )
        ax.grid(axis="y", alpha=0.3)
    axes[0].set_ylabel("rate [%] (95 % Wilson interval)")
    handles, labels = axes[0].get_legend_handles_labels()
    if paper:
        handles.append(plt.Line2D([], [], marker="D", color="black", ls="none"))
        labels.append("paper")
    # below the panels, where no bar can be under it
    figure.legend(handles, labels, loc="lower center", ncol=len(handles), fontsize=8, frameon=False)
    if title:
        figure.suptitle(title)
    figure.tight_layout(rect=(0, 0.06, 1, 1))
    return figure


def _numeric(values: list[str]) -> bool:
    try:
        [float(v) for v in values]
    except (TypeError, ValueError):
        return False
    return True


def sweep_figures(rows: list[dict], *, rates: Sequence[str] = tuple(RATES)) -> dict[str, Figure]:
    """One figure per swept setting: each rate (rows of panels) against it, per opponent (columns),
    a line per controller (and per value of the other swept settings), 95 % Wilson bands."""
    if not rows or not rows[0].get("point"):
        return {}
    axes_names = list(rows[0]["point"])
    opponents = list(dict.fromkeys(r["opponent"] for r in rows))
    figures = {}
    for axis in axes_names:
        values = list(dict.fromkeys(str(r["point"][axis]) for r in rows))
        numeric = _numeric(values)
        position = {v: (float(v) if numeric else i) for i, v in enumerate(values)}
        figure, panels = plt.subplots(
            len(rates),
            len(opponents),
            figsize=(3.1 * len(opponents), 2.3 * len(rates)),
            sharex=True,
            sharey=True,
            squeeze=False,
        )
        lines: dict[tuple, list[dict]] = defaultdict(list)
        for r in rows:
            others = tuple((k, v) for k, v in r["point"].items() if k != axis)
            lines[(r["opponent"], r["controller"], others)].append(r)
        styles = ["-", "--", ":", "-."]
        other_keys = list(dict.fromkeys(key[2] for key in lines))
        for (opponent, controller, others), members in lines.items():
            members.sort(key=lambda r: position[str(r["point"][axis])])
            col = opponents.index(opponent)
            label = controller + (" " + ", ".join(f"{k}={v}" for k, v in others) if others else "")
            style = styles[other_keys.index(others) % len(styles)]
            xs = [position[str(r["point"][axis])] for r in members]
            color = CONTROLLER_COLORS.get(controller)
            marker, width, size = CONTROLLER_MARKS.get(controller, ("o", 1.4, 3.0))
            for row_index, name in enumerate(rates):
                ax = panels[row_index][col]
                triples = [_rate(r, name) for r in members]
                ax.plot(
                    xs,
                    [t[0] * 100 for t in triples],
                    style,
                    marker=marker,
                    lw=width,
                    ms=size,
                    color=color,
                    label=label,
                    zorder=3 - width / 4,  # thinner lines on top
                )
                if len(xs) == 1:  # a band needs two points: whiskers instead
                    value, low, high = (v * 100 for v in triples[0])
                    ax.errorbar(
                        xs, [value], yerr=[[value - low], [high - value]], fmt="none", ecolor=color, capsize=3
                    )
                else:
                    ax.fill_between(
                        xs,
                        [t[1] * 100 for t in triples],
                        [t[2] * 100 for t in triples],
                        color=color,
                        alpha=0.15,
                        lw=0,
                    )
        for row_index, name in enumerate(rates):
            panels[row_index][0].set_ylabel(f"{name} [%]")
            for col, opponent in enumerate(opponents):
                ax = panels[row_index][col]
                ax.set_ylim(-3, 103)
                ax.grid(alpha=0.3)
                if row_index == 0:
                    ax.set_title(opponent)
                if row_index == len(rates) - 1:
                    ax.set_xlabel(axis)
                    if not numeric:
                        ax.set_xticks(range(len(values)), values)
        handles, labels = panels[0][0].get_legend_handles_labels()
        figure.legend(
            handles,
            labels,
            loc="upper center",
            ncol=min(len(labels), 6),
            fontsize=8,
            bbox_to_anchor=(0.5, 1.0 + 0.25 / len(rates)),
        )
        figure.tight_layout()
        figures[axis] = figure
    return figures


def belief_figure(decisions: list[dict], *, title: str = "") -> Figure:
    """The paper's level-estimation figure: P(k) of opponent levels 0..2 and P_c at every decision."""
    figure, (top, bottom) = plt.subplots(2, 1, figsize=(7, 4.2), sharex=True, height_ratios=(2, 1))
    t = [d["t"] for d in decisions]
    for k, color in enumerate(("#e07b00", "#7a3db8", "#158a8a")):
        top.step(t, [d["belief"][k] for d in decisions], where="post", color=color, label=f"P(level {k})")
    top.set_ylim(0, 1)
    top.set_ylabel("belief P(k)")
    top.legend(fontsize=8, ncol=3, loc="upper right")
    top.grid(alpha=0.3)
    bottom.step(t, [d["potential"] for d in decisions], where="post", color="black")
    bottom.set_ylabel("P_c")
    bottom.set_xlabel("time [s]")
    bottom.grid(alpha=0.3)
    if title:
        top.set_title(title)
    figure.tight_layout()
    return figure


def case_figure(
    ticks: list[dict],
    decisions: list[dict],
    *,
    at: Sequence[int],
    size: float = 0.3,
    track=(0.65, 2.35),
    title: str = "",
) -> Figure:
    """The paper's case figure: at each chosen decision (indices into ``decisions``) a panel of
    the track around the robots, drawn to scale: both robots' squares, their paths, and the best,
    fail-safe and mixed references of that decision."""
    chosen = [decisions[i] for i in at if 0 <= i < len(decisions)] or decisions[:1]
    by_step = {t["step"]: t for t in ticks}
    opponents = [_opponent_at(d, by_step.get(d["step"] - 1)) for d in chosen]
    windows = [_case_window(d, o, size) for d, o in zip(chosen, opponents, strict=True)]
    cols = min(2, len(chosen))
    rows = -(-len(chosen) // cols)
    y_low, y_high = track[0] - 0.15, track[1] + 0.15
    panel_w = 11.0 / cols
    panel_h = max(panel_w * (y_high - y_low) / max(hi - lo for lo, hi in windows), 1.2)
    figure, axes = plt.subplots(rows, cols, figsize=(11, rows * (panel_h + 0.7) + 0.5), squeeze=False)
    ego_x, ego_y = [t["ego_x"] for t in ticks], [t["ego_y"] for t in ticks]
    opponent_x, opponent_y = [t["opponent_x"] for t in ticks], [t["opponent_y"] for t in ticks]
    for n, (decision, opponent, (x_low, x_high)) in enumerate(zip(chosen, opponents, windows, strict=True)):
        ax = axes[n // cols][n % cols]
        ax.plot(ego_x, ego_y, color="#1e5ae6", lw=0.8, alpha=0.6, label="ego path")
        ax.plot(opponent_x, opponent_y, color="#d62020", lw=0.8, alpha=0.6, label="opponent path")
        for name in ("best", "fail_safe", "mixed"):
            points = decision[name]
            ax.plot(
                [p[0] for p in points],
                [p[1] for p in points],
                color=REFERENCE_COLORS[name],
                lw=1.8 if name == "mixed" else 1.1,
                ls="-" if name == "mixed" else "--",
                label=name.replace("_", "-"),
            )
        start = decision["mixed"][0]
        ax.add_patch(
            Rectangle((start[0] - size / 2, start[1] - size / 2), size, size, color="#1e5ae6", alpha=0.5)
        )
        if opponent is not None:
            ox, oy = opponent
            ax.add_patch(Rectangle((ox - size / 2, oy - size / 2), size, size, color="#d62020", alpha=0.5))
        for wall in track:
            ax.axhline(wall, color="black", lw=0.8)
        ax.set_xlim(x_low, x_high)
        ax.set_ylim(y_low, y_high)
        ax.set_aspect("equal", adjustable="box")
        ax.set_title(f"decision at {decision['t']:.0f} s", fontsize=9)
        ax.set_xlabel("x [m]", fontsize=8)
        ax.set_ylabel("y [m]", fontsize=8)
        ax.tick_params(labelsize=7)
    for n in range(len(chosen), rows * cols):
        axes[n // cols][n % cols].set_visible(False)
    handles, labels = axes[0][0].get_legend_handles_labels()
    figure.legend(handles, labels, fontsize=8, ncol=5, loc="lower center")
    if title:
        figure.suptitle(title)
    figure.tight_layout(rect=(0, 0.06, 1, 1))
    return figure


def _opponent_at(decision: dict, before: dict | None) -> tuple[float, float] | None:
    """The opponent's position [m] when ``decision`` was made: the step before's tick, or at the
    first step the start of its predictions."""
    if before is not None:
        return before["opponent_x"], before["opponent_y"]
    predicted = decision.get("predicted")
    return (predicted[0][0][0], predicted[0][0][1]) if predicted else None


def _case_window(decision: dict, opponent: tuple[float, float] | None, size: float) -> tuple[float, float]:
    """x range [m] of a case panel: from 1 m behind the rearmost robot to past the references' end."""
    xs = [p[0] for name in ("best", "fail_safe", "mixed") for p in decision[name]]
    if opponent is not None:
        xs.append(opponent[0])
    return min(xs) - 1.0, max(xs) + size


PAIRED_COLORS = {"up": "#1f5fd6", "down": "#d62020", "flat": "#8c8c8c"}
"""Paired plot: a participant whose rate rose under the second controller, fell, or stayed."""


def paired_figure(comparison: dict, *, title: str = "") -> Figure:
    """The paired plot of a participant-level comparison (``human_analysis.compare``): each
    participant's rate under the first and the second controller joined by a line (blue up, red
    down, grey level), and each controller's mean rate with its 95 % t interval."""
    first, second = comparison["first"], comparison["second"]
    summary = comparison["summary"]
    figure, ax = plt.subplots(figsize=(4.6, 4.2))
    for row in comparison["participants"]:
        a, b = row["first"]["rate"] * 100, row["second"]["rate"] * 100
        kind = "up" if b > a else "down" if b < a else "flat"
        ax.plot([0, 1], [a, b], color=PAIRED_COLORS[kind], alpha=0.55, marker="o", markersize=4, lw=1.4)
    for x, key in ((0, "first_mean"), (1, "second_mean")):
        mean = summary[key]
        if mean["mean"] is None:
            continue
        low = mean["ci_low"] if mean["ci_low"] is not None else mean["mean"]
        high = mean["ci_high"] if mean["ci_high"] is not None else mean["mean"]
        ax.errorbar(
            [x + (0.08 if x else -0.08)],
            [mean["mean"] * 100],
            yerr=[[(mean["mean"] - low) * 100], [(high - mean["mean"]) * 100]],
            fmt="D",
            color="black",
            capsize=4,
            markersize=5,
        )
    ax.set_xticks([0, 1], [first, second])
    ax.set_xlim(-0.35, 1.35)
    ax.set_ylim(-3, 103)
    ax.set_ylabel(f"{comparison['metric']} rate [%]")
    ax.grid(axis="y", alpha=0.3)
    ax.set_title(title or f"{comparison['metric']} rate by participant (n {summary['n']})", fontsize=10)
    figure.tight_layout()
    return figure


def exclusion_figure(counts: dict[str, int], *, title: str = "Trials left out, by reason") -> Figure:
    """Horizontal bars: trials per reason they were left out of the results [-]."""
    names = list(counts)
    figure, ax = plt.subplots(figsize=(6, 1.4 + 0.35 * max(len(names), 1)))
    ax.barh(names, [counts[n] for n in names], color="#8c8c8c")
    for y, name in enumerate(names):
        ax.text(counts[name], y, f" {counts[name]}", va="center", fontsize=8)
    ax.invert_yaxis()
    ax.set_xlabel("trials [-]")
    ax.set_title(title, fontsize=10)
    ax.grid(axis="x", alpha=0.3)
    figure.tight_layout()
    return figure

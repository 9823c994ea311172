"""Simulated studies: every (opponent, controller) cell, trial i with seed ``seed + i``, in parallel."""

from __future__ import annotations

import os
import sys
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field

from tqdm import tqdm

from app.race.chaser_rates import format_race_table, is_race, race_rates, succeeded
from app.race.executors import Executor, make_executor
from app.race.players import SIMULATED_OPPONENTS, Workshop, parse_controller, parse_race
from app.race.runner import Cell, mpc_fallbacks, run_cells, run_one
from app.race.stats import wilson_interval
from controllers.config import Settings

PAPER_BLOCKING_RATE = {
    ("level0", "conventional"): 1.0,
    ("level0", "mixed"): 1.0,
    ("level1", "conventional"): 1.0,
    ("level1", "mixed"): 1.0,
    ("level2", "conventional"): 1.0,
    ("level2", "mixed"): 1.0,
    ("random", "conventional"): 0.94,
    ("random", "mixed"): 0.965,
    ("human", "conventional"): 0.795,
    ("human", "mixed"): 0.91,
}
"""Blocking rates the paper reports (Fig. 7), as fractions; 'greedy' is ours and has none."""


@dataclass(frozen=True)
class StudyPlan:
    """What to simulate: each opponent against each controller, ``trials`` seeds from ``seed``."""

    opponents: tuple[str, ...]
    controllers: tuple[str, ...]
    trials: int
    seed: int = 0
    settings: Settings = field(default_factory=Settings)

    def __post_init__(self) -> None:
        if self.trials <= 0:
            raise ValueError(f"trials must be > 0, got {self.trials}")
        for name in self.opponents:
            if any(spec.kind not in SIMULATED_OPPONENTS for spec in parse_race(name)):
                raise ValueError(f"opponent {name!r} cannot be simulated in a study")
        for name in self.controllers:
            parse_controller(name)
        if not self.opponents or not self.controllers:
            raise ValueError("a study needs at least one opponent and one controller")

    def tasks(self) -> list[tuple[str, str, int]]:
        """(opponent, controller, seed) of every trial, cell by cell."""
        return [
            (o, c, self.seed + i)
            for o in self.opponents
            for c in self.controllers
            for i in range(self.trials)
        ]


_WORKSHOP: Workshop | None = None


def init_worker(settings: dict) -> None:
    """Process-pool initializer: build this worker's drivers once, from ``Settings.to_dict()``."""
    global _WORKSHOP
    _WORKSHOP = Workshop(Settings.from_dict(settings))


def run_chunk(tasks: list[tuple[str, str, int]]) -> list[dict]:
    """The summaries of ``(opponent, controller, seed)`` tasks, in this (initialised) worker."""
    assert _WORKSHOP is not None, "worker not initialised"
    return [run_one(_WORKSHOP, *task) for task in tasks]


def study_cells(plan: StudyPlan) -> list[Cell]:
    """The plan's cells, opponent by opponent, controller by controller."""
    return [
        Cell(plan.settings, o, c, plan.trials, plan.seed) for o in plan.opponents for c in plan.controllers
    ]


def run_trials(
    plan: StudyPlan, *, workers: int = 1, chunk: int = 10, executor: Executor | None = None
) -> Iterator[dict]:
    """Every trial's summary as it finishes (order not guaranteed with several workers).

    executor: where to run (default: ``workers`` local processes, or this process for 1).
    """
    own = executor is None
    executor = executor or make_executor(workers=workers)
    try:
        for _, summary in run_cells(study_cells(plan), executor, chunk=chunk):
            yield summary
    finally:
        if own:
            executor.close()


def summarise(plan: StudyPlan, trials: list[dict]) -> list[dict]:
    """One row per (opponent, controller): counts, blocking rate, its Wilson interval, clean rate."""
    rows = []
    for opponent in plan.opponents:
        for controller in plan.controllers:
            cell = [t for t in trials if t["opponent"] == opponent and t["controller"] == controller]
            n = len(cell)
            counts = {k: sum(t["outcome"] == k for t in cell) for k in ("blocked", "collision", "overtaken")}
            blocking = sum(succeeded(t, "blocking") for t in cell)  # blocked + collision with one chaser
            low, high = wilson_interval(blocking, n)
            decisions = sum(t["decisions"] for t in cell)
            decision_mean = sum(t["decision_mean_s"] * t["decisions"] for t in cell) / max(decisions, 1)
            mpc = mpc_fallbacks(cell).values()
            failures, solves = sum(m["failures"] for m in mpc), sum(m["solves"] for m in mpc)
            extra = {"race_rates": race_rates(cell)} if cell and is_race(cell[0]) else {}
            rows.append(
                {
                    **extra,
                    "opponent": opponent,
                    "controller": controller,
                    "trials": n,
                    **counts,
                    "blocking_rate": blocking / n if n else 0.0,
                    "ci_low": low,
                    "ci_high": high,
                    "clean_rate": counts["blocked"] / n if n else 0.0,
                    "decision_mean_ms": decision_mean * 1e3,
                    "mpc_solves": solves,
                    "mpc_failures": failures,
                    "paper_blocking_rate": PAPER_BLOCKING_RATE.get((opponent, controller)),
                    "seeds": [plan.seed, plan.seed + plan.trials - 1],
                }
            )
    return rows


class Progress:
    """A tqdm progress bar on stderr with rate and ETA ('trials' by default)."""

    def __init__(self, total: int, *, label: str = "trials", stream=None, initial: int = 0):
        self.total, self.label = total, label
        self._bar = tqdm(
            total=total,
            initial=initial,
            unit=f" {label}" if not label.startswith(" ") else label,
            file=stream or sys.stderr,
            dynamic_ncols=True,
            mininterval=0.2,
            smoothing=0.1,
        )

    @property
    def done(self) -> int:
        """Items counted so far [-]."""
        return int(self._bar.n)

    def advance(self, n: int = 1) -> None:
        """Count ``n`` more finished items."""
        self._bar.update(n)
        if self._bar.n >= self.total:
            self.close()

    def close(self) -> None:
        """Draw the last state and end the bar's line."""
        self._bar.close()


def run_study(
    plan: StudyPlan,
    *,
    workers: int = 1,
    progress: Progress | None = None,
    on_trial: Callable[[dict], None] | None = None,
    executor: Executor | None = None,
) -> dict:
    """Run the plan; returns {"config": ..., "rows": [...], "trials": [...], "wall_s": ...}.

    executor: where to run (default: ``workers`` local processes); its worker count is reported.
    """
    started = time.perf_counter()
    trials = []
    if executor is not None:
        workers = executor.workers
    for summary in run_trials(plan, workers=workers, executor=executor):
        trials.append(summary)
        if on_trial is not None:
            on_trial(summary)
        if progress is not None:
            progress.advance()
    trials.sort(
        key=lambda t: (
            plan.opponents.index(t["opponent"]),
            plan.controllers.index(t["controller"]),
            t["seed"],
        )
    )
    return {
        "config": {
            "opponents": list(plan.opponents),
            "controllers": list(plan.controllers),
            "trials": plan.trials,
            "seed": plan.seed,
            "workers": workers,
            "cpu_count": os.cpu_count(),
            "settings": plan.settings.to_dict(),
        },
        "rows": summarise(plan, trials),
        "trials": trials,
        "wall_s": time.perf_counter() - started,
    }


def format_table(rows: list[dict]) -> str:
    """The study as a text table beside the paper's numbers; races against several chasers in a
    table of their own below (``chaser_rates.format_race_table``)."""
    races = [dict(r, race=r["opponent"]) for r in rows if "race_rates" in r]
    rows = [r for r in rows if "race_rates" not in r]
    single = _single_table(rows) if rows else ""
    if not races:
        return single
    return (single + "\n\n" if single else "") + format_race_table(races)


def _single_table(rows: list[dict]) -> str:
    header = (
        f"{'opponent':<9} {'controller':<12} {'n':>4} {'blocking':>9} {'95% CI':>15} {'clean':>7} "
        f"{'coll.':>5} {'overt.':>6} {'paper':>7} {'decision':>9}"
    )
    lines = [header, "-" * len(header)]
    for r in rows:
        paper = "" if r["paper_blocking_rate"] is None else f"{r['paper_blocking_rate']:.1%}"
        ci = f"[{r['ci_low']:.1%}, {r['ci_high']:.1%}]"
        lines.append(
            f"{r['opponent']:<9} {r['controller']:<12} {r['trials']:>4} {r['blocking_rate']:>9.1%} {ci:>15} "
            f"{r['clean_rate']:>7.1%} {r['collision']:>5} {r['overtaken']:>6} {paper:>7} "
            f"{r['decision_mean_ms'] * 1000:>6.0f} us"
        )
    return "\n".join(lines)

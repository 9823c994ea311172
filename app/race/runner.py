"""The one runner of simulated trials: cells of (settings, opponent, controller, seeds) on an executor.

A study is the cells of one settings object; a sweep is the cells of many. Trial i of every cell
uses seed ``seed + i``, so every comparison between cells is paired. Tasks are chunks of a cell's
seeds; each worker process builds one ``Workshop`` (solvers, game model) per settings and keeps it.
"""

from __future__ import annotations

import json
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass, field

from app.race.executors import Executor
from app.race.multi import MultiTrial
from app.race.players import SIMULATED_OPPONENTS, Workshop, parse_controller, parse_opponent, parse_race
from app.race.trial import Trial
from controllers.config import Settings

"""Opponent kinds a cell can simulate (no person, no file)."""


@dataclass(frozen=True)
class Cell:
    """One (settings, opponent, controller) with ``trials`` seeds from ``seed``.

    point: the swept settings of this cell as ``(name, value)`` pairs (empty for a study).
    """

    settings: Settings
    opponent: str
    controller: str
    trials: int
    seed: int = 0
    point: tuple[tuple[str, object], ...] = field(default=())

    def __post_init__(self) -> None:
        if self.trials <= 0:
            raise ValueError(f"trials must be > 0, got {self.trials}")
        if any(spec.kind not in SIMULATED_OPPONENTS for spec in parse_race(self.opponent)):
            raise ValueError(f"opponent {self.opponent!r} cannot be simulated")
        parse_controller(self.controller)

    @property
    def key(self) -> str:
        """A stable text naming the cell: its point, opponent and controller."""
        return json.dumps([[list(p) for p in self.point], self.opponent, self.controller])

    @property
    def seeds(self) -> range:
        """The cell's seeds."""
        return range(self.seed, self.seed + self.trials)


@dataclass(frozen=True)
class Task:
    """A chunk of one cell's seeds, as shipped to a worker (settings as JSON: plain data only)."""

    cell: str
    settings_json: str
    opponent: str
    controller: str
    seeds: tuple[int, ...]


_WORKSHOPS: dict[str, Workshop] = {}


def workshop_for(settings_json: str) -> Workshop:
    """This process's Workshop for the settings (built on first use, then reused)."""
    workshop = _WORKSHOPS.get(settings_json)
    if workshop is None:
        workshop = Workshop(Settings.from_dict(json.loads(settings_json)))
        _WORKSHOPS[settings_json] = workshop
    return workshop


def run_one(workshop: Workshop, opponent: str, controller: str, seed: int) -> dict:
    """One simulated trial's summary (outcome, times, gap, MPC counters) with its cell and seed;
    ``opponent`` 'level1+level2' races the ego against several chasers (``app.race.multi``)."""
    ego = workshop.ego(controller)
    if "+" in opponent:
        race = MultiTrial(
            workshop.settings, ego=ego, chasers=workshop.chasers(parse_race(opponent)), seed=seed
        )
    else:
        race = Trial(
            workshop.settings, ego=ego, opponent=workshop.opponent(parse_opponent(opponent)), seed=seed
        )
    summary = race.run().to_dict()
    summary.update(opponent=opponent, controller=controller)
    return summary


def run_task(task: Task) -> list[dict]:
    """The summaries of a task's trials, in seed order (runs inside a worker)."""
    workshop = workshop_for(task.settings_json)
    return [run_one(workshop, task.opponent, task.controller, seed) for seed in task.seeds]


def make_tasks(
    cells: Iterable[Cell], *, chunk: int = 10, done: Callable[[str, int], bool] | None = None
) -> list[Task]:
    """Chunks of at most ``chunk`` seeds per cell, leaving out the (cell key, seed) that ``done`` says ran."""
    tasks = []
    settings_json: dict[int, str] = {}
    for cell in cells:
        text = settings_json.setdefault(
            id(cell.settings), json.dumps(cell.settings.to_dict(), sort_keys=True)
        )
        seeds = [s for s in cell.seeds if done is None or not done(cell.key, s)]
        for i in range(0, len(seeds), chunk):
            tasks.append(Task(cell.key, text, cell.opponent, cell.controller, tuple(seeds[i : i + chunk])))
    return tasks


def run_cells(
    cells: Iterable[Cell],
    executor: Executor,
    *,
    chunk: int = 10,
    done: Callable[[str, int], bool] | None = None,
) -> Iterator[tuple[str, dict]]:
    """``(cell key, trial summary)`` of every trial not yet ``done``, as chunks finish on the executor."""
    tasks = make_tasks(cells, chunk=chunk, done=done)
    for task, summaries in executor.map_unordered(run_task, tasks):
        for summary in summaries:
            yield task.cell, summary


def mpc_fallbacks(summaries: list[dict]) -> dict:
    """Per robot, the cell's MPC solves, failed solves (the shifted previous solution or, after
    it, the slow-down took over), slow-downs among them, and the trials with any failure."""
    out = {}
    for role in ("ego", "opponent"):
        counters = [s["mpc"][role] for s in summaries if role in s["mpc"]]  # a human has no MPC
        out[role] = {
            "solves": sum(c["solves"] for c in counters),
            "failures": sum(c["failures"] for c in counters),
            "fallback_stop": sum(c["fallback_stop"] for c in counters),
            "trials": sum(1 for c in counters if c["failures"]),
        }
    return out

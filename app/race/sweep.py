"""Sweeps: a grid over settings x opponents x controllers x seeds, resumable, paired across cells.

Every grid point is a settings object; every (point, opponent, controller) is a cell of the one
runner (``app.race.runner``); trial i of every cell uses seed ``seed + i``, so any two cells
compare on paired seeds. Finished trials go to a journal (``OUT.journal.jsonl``, a line per trial,
flushed as each arrives), so an interrupt loses only the running trials and a rerun of the same
command skips everything journaled. A finished cell is stored in SQLite as one study (the same
tables as ``racelab study --db``), its ``config.sweep`` naming the sweep and the cell.
"""

from __future__ import annotations

import hashlib
import itertools
import json
import logging
import math
import sqlite3
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from types import SimpleNamespace

from app.race.chaser_rates import format_race_table, is_race, race_rates, succeeded
from app.race.executors import Executor
from app.race.runner import Cell, mpc_fallbacks, run_cells
from app.race.stats import mcnemar_exact, wilson_interval
from controllers.config import Settings, SettingsError, known_settings

log = logging.getLogger(__name__)

OUTCOME_RATES = (
    ("blocking", ("blocked", "collision")),
    ("clean", ("blocked",)),
    ("collision", ("collision",)),
    ("overtake", ("overtaken",)),
)
"""Each reported rate and the outcomes it counts: blocking as the paper counts it (blocked +
collision), clean (blocked alone), collision, overtake."""

PAIRED_RATES = ("blocking", "clean")
"""Rates compared between controllers on paired seeds (exact McNemar test)."""


class SweepError(ValueError):
    """A grid, journal or plan that cannot be used (one line for the command line)."""


def parse_axis(text: str) -> tuple[str, tuple[str, ...]]:
    """'section.field=START:STOP:STEP' (inclusive) or 'section.field=V1,V2,...' -> (name, values as text).

    'trajectory.library=3x3,5x5,7x7' sweeps the candidate libraries (``controllers.config``).
    Values are checked against the setting's type by ``Settings.with_overrides`` when the plan is made.
    """
    name, sep, spec = text.partition("=")
    name, spec = name.strip(), spec.strip()
    if not sep or not spec:
        raise SweepError(f"--grid {text!r}: expected section.field=START:STOP:STEP or section.field=V1,V2")
    if name not in known_settings() and name != "trajectory.library":
        raise SweepError(f"--grid: unknown setting {name!r} (see 'racelab settings')")
    if ":" in spec:
        parts = spec.split(":")
        try:
            start, stop, step = (float(p) for p in parts)
        except ValueError:
            raise SweepError(f"--grid {text!r}: START:STOP:STEP must be three numbers") from None
        if not all(math.isfinite(v) for v in (start, stop, step)) or step <= 0 or stop < start:
            raise SweepError(f"--grid {text!r}: needs finite START <= STOP and STEP > 0")
        count = int(math.floor((stop - start) / step + 1e-9)) + 1
        if count > 1000:
            raise SweepError(f"--grid {text!r}: {count} values, at most 1000")
        decimals = max(_decimals(parts[0]), _decimals(parts[2]))
        values = tuple(f"{round(start + i * step, decimals):.{decimals}f}" for i in range(count))
    else:
        values = tuple(v.strip() for v in spec.split(",") if v.strip())
    if not values:
        raise SweepError(f"--grid {text!r}: no values")
    if len(set(values)) != len(values):
        raise SweepError(f"--grid {text!r}: a value is repeated")
    return name, values


def _decimals(text: str) -> int:
    text = text.strip()
    return len(text.split(".", 1)[1]) if "." in text else 0


@dataclass(frozen=True)
class SweepPlan:
    """The grid (axes of setting values), opponents, controllers and seeds of a sweep.

    axes: ((setting name, values as text), ...), the grid is their product (none: one point);
    baseline: the controller every other one is compared with on paired seeds (default: the first).
    """

    axes: tuple[tuple[str, tuple[str, ...]], ...]
    opponents: tuple[str, ...]
    controllers: tuple[str, ...]
    trials: int
    seed: int = 0
    settings: Settings = field(default_factory=Settings)
    baseline: str | None = None

    def __post_init__(self) -> None:
        names = [name for name, _ in self.axes]
        if len(set(names)) != len(names):
            raise SweepError("--grid: a setting is swept twice")
        if not self.opponents or not self.controllers:
            raise SweepError("a sweep needs at least one opponent and one controller")
        if self.baseline is not None and self.baseline not in self.controllers:
            raise SweepError(f"--baseline {self.baseline!r} is not one of the controllers")

    @property
    def reference(self) -> str:
        """The baseline controller."""
        return self.baseline or self.controllers[0]

    def points(self) -> list[tuple[tuple[str, str], ...]]:
        """Every grid point as ((name, value), ...), the last axis varying fastest."""
        names = [name for name, _ in self.axes]
        return [
            tuple(zip(names, combo, strict=True)) for combo in itertools.product(*(v for _, v in self.axes))
        ]

    def settings_at(self, point: tuple[tuple[str, str], ...]) -> Settings:
        """The settings of one grid point (SweepError naming the bad value)."""
        try:
            return self.settings.with_overrides([f"{name}={value}" for name, value in point])
        except SettingsError as error:
            raise SweepError(f"--grid: {error}") from None

    def cells(self) -> list[Cell]:
        """Every (point, opponent, controller) cell."""
        cells = []
        for point in self.points():
            settings = self.settings_at(point)
            for opponent in self.opponents:
                for controller in self.controllers:
                    cells.append(Cell(settings, opponent, controller, self.trials, self.seed, point))
        return cells

    def to_dict(self) -> dict:
        """JSON-ready description (the journal's header and the output's config)."""
        return {
            "axes": [[name, list(values)] for name, values in self.axes],
            "opponents": list(self.opponents),
            "controllers": list(self.controllers),
            "trials": self.trials,
            "seed": self.seed,
            "baseline": self.reference,
            "settings": self.settings.to_dict(),
        }

    @property
    def fingerprint(self) -> str:
        """A short hash of the plan: a journal or stored cell belongs to the sweep with the same one."""
        text = json.dumps(self.to_dict(), sort_keys=True)
        return hashlib.sha256(text.encode()).hexdigest()[:16]


class Journal:
    """The append-only record of a sweep's finished trials (JSON lines, the first one the plan)."""

    def __init__(self, path: Path, plan: SweepPlan):
        self.path = path
        self.trials: dict[str, dict[int, dict]] = {}
        """Finished trial summaries by cell key and seed."""
        if path.exists() and path.stat().st_size > 0:
            self._load(plan)
        else:
            header = {"type": "sweep", "fingerprint": plan.fingerprint, "plan": plan.to_dict()}
            path.write_text(json.dumps(header) + "\n")
        self._handle = path.open("a")

    def _load(self, plan: SweepPlan) -> None:
        lines = self.path.read_text().splitlines()
        try:
            header = json.loads(lines[0])
        except (json.JSONDecodeError, IndexError):
            raise SweepError(f"journal {self.path} is not a sweep journal (first line unreadable)") from None
        if not isinstance(header, dict) or header.get("type") != "sweep":
            raise SweepError(f"journal {self.path} is not a sweep journal")
        if header.get("fingerprint") != plan.fingerprint:
            raise SweepError(
                f"journal {self.path} belongs to another sweep (other grid, opponents, controllers, trials, "
                "seed or settings): give another --out or remove it"
            )
        for number, line in enumerate(lines[1:], start=2):
            try:
                entry = json.loads(line)
                cell, summary = entry["cell"], entry["summary"]
                self.trials.setdefault(cell, {})[int(summary["seed"])] = summary
            except (json.JSONDecodeError, KeyError, TypeError, ValueError):
                if number == len(lines):  # a line cut short by an interrupt: that trial reruns
                    log.warning("journal %s: ignoring its unfinished last line", self.path)
                    continue
                raise SweepError(f"journal {self.path} line {number} is malformed") from None

    def done(self, cell: str, seed: int) -> bool:
        """Whether this cell's trial of this seed is journaled."""
        return seed in self.trials.get(cell, {})

    def add(self, cell: str, summary: dict) -> None:
        """Journal one finished trial (flushed at once)."""
        self.trials.setdefault(cell, {})[int(summary["seed"])] = summary
        self._handle.write(json.dumps({"cell": cell, "summary": summary}) + "\n")
        self._handle.flush()

    def close(self) -> None:
        """Close the file."""
        self._handle.close()


class CellStore:
    """Finished cells into SQLite, one study per cell (``StudySink``), tagged with the sweep."""

    def __init__(self, path: Path, plan: SweepPlan):
        self.path, self.plan = path, plan
        self.stored = self._stored_cells()

    def _stored_cells(self) -> set[str]:
        if not self.path.exists():
            return set()
        connection = sqlite3.connect(self.path, timeout=30)
        try:
            rows = connection.execute(
                "SELECT json_extract(config, '$.sweep.cell') FROM studies "
                "WHERE json_extract(config, '$.sweep.fingerprint') = ? AND status = 'finished'",
                [self.plan.fingerprint],
            ).fetchall()
        except sqlite3.OperationalError:  # no studies table yet
            return set()
        finally:
            connection.close()
        return {row[0] for row in rows}

    def add(self, cell: Cell, summaries: list[dict]) -> int | None:
        """Store a finished cell as one study (skipped when this sweep stored it before); its id."""
        from app.storage.study_sink import StudySink

        if cell.key in self.stored:
            return None
        tasks = [(cell.opponent, cell.controller, s) for s in cell.seeds]
        plan = SimpleNamespace(
            opponents=(cell.opponent,),
            controllers=(cell.controller,),
            trials=cell.trials,
            seed=cell.seed,
            settings=cell.settings,
            tasks=lambda: tasks,
        )
        sink = StudySink(self.path, plan)
        try:
            for summary in sorted(summaries, key=lambda s: s["seed"]):
                sink.add(summary)
        finally:
            sink.close()
        tag = {"fingerprint": self.plan.fingerprint, "cell": cell.key, "point": dict(cell.point)}
        connection = sqlite3.connect(self.path, timeout=30, isolation_level=None)
        try:
            connection.execute("BEGIN IMMEDIATE")  # take the write lock up front (WAL)
            connection.execute(
                "UPDATE studies SET config = json_set(config, '$.sweep', json(?)) WHERE id = ?",
                [json.dumps(tag), sink.study_id],
            )
            connection.execute("COMMIT")
        finally:
            connection.close()
        self.stored.add(cell.key)
        return sink.study_id


def rates(summaries: list[dict]) -> dict:
    """Counts, and each rate of ``OUTCOME_RATES`` with its 95 % Wilson interval, for one cell."""
    n = len(summaries)
    counts = {k: sum(s["outcome"] == k for s in summaries) for k in ("blocked", "collision", "overtaken")}
    row: dict = {"trials": n, **counts}
    for name, _ in OUTCOME_RATES:
        hits = sum(succeeded(s, name) for s in summaries)  # a race of several chasers: chaser_rates
        low, high = wilson_interval(hits, n)
        row[f"{name}_rate"] = hits / n if n else 0.0
        row[f"{name}_low"], row[f"{name}_high"] = low, high
    return row


def paired_test(
    first: list[dict], second: list[dict], outcomes: tuple[str, ...], metric: str | None = None
) -> dict:
    """Exact McNemar test of two cells on their common seeds, for 'success' = outcome in ``outcomes``
    (or, given ``metric``, ``chaser_rates.succeeded``: the same for two-robot trials, and a race's
    own rule for races against several chasers).

    Returns pairs, only_first and only_second (discordant pairs), p_value.
    """

    def success(summary: dict) -> bool:
        return succeeded(summary, metric) if metric is not None else summary["outcome"] in outcomes

    a = {s["seed"]: success(s) for s in first}
    b = {s["seed"]: success(s) for s in second}
    seeds = sorted(a.keys() & b.keys())
    only_first = sum(a[s] and not b[s] for s in seeds)
    only_second = sum(b[s] and not a[s] for s in seeds)
    return {
        "pairs": len(seeds),
        "only_first": only_first,
        "only_second": only_second,
        "p_value": mcnemar_exact(only_first, only_second),
    }


def summarise(plan: SweepPlan, cells: list[Cell], trials: dict[str, dict[int, dict]]) -> list[dict]:
    """One row per cell: its point, rates with intervals, and the paired tests against the baseline."""
    by_cell = {cell.key: sorted(trials.get(cell.key, {}).values(), key=lambda s: s["seed"]) for cell in cells}
    index = {(c.point, c.opponent, c.controller): c.key for c in cells}
    rows = []
    for cell in cells:
        summaries = by_cell[cell.key]
        row = {"point": dict(cell.point), "opponent": cell.opponent, "controller": cell.controller}
        row.update(rates(summaries))
        decisions = sum(s["decisions"] for s in summaries)
        row["decision_mean_ms"] = (
            sum(s["decision_mean_s"] * s["decisions"] for s in summaries) / max(decisions, 1) * 1e3
        )
        row["seeds"] = [cell.seed, cell.seed + cell.trials - 1]
        row["mpc"] = mpc_fallbacks(summaries)
        if summaries and is_race(summaries[0]):
            row["race_rates"] = race_rates(summaries)
        reference = index.get((cell.point, cell.opponent, plan.reference))
        if reference is not None and cell.controller != plan.reference:
            row["baseline"] = plan.reference
            for name in PAIRED_RATES:
                outcomes = dict(OUTCOME_RATES)[name]
                row[f"{name}_paired"] = paired_test(summaries, by_cell[reference], outcomes, name)
        rows.append(row)
    return rows


def format_table(rows: list[dict]) -> str:
    """The sweep as text: a line per cell, rates with 95 % Wilson intervals, the paired p-values."""
    names = list(rows[0]["point"]) if rows else []
    point_width = max([len(", ".join(f"{k}={v}" for k, v in r["point"].items())) for r in rows] + [5])
    w = len("100.0% [100.0%,100.0%]")  # the widest rate with its interval
    opponent_width = max([len(r["opponent"]) for r in rows] + [8])  # wider for races 'level1+level2'

    header = (
        f"{'point':<{point_width}} {'opponent':<{opponent_width}} {'controller':<12} {'n':>4} "
        f"{'blocking':>{w}} {'clean':>{w}} {'collision':>{w}} {'overtake':>{w}} {'p clean':>8} {'p block':>8}"
    )
    lines = [header, "-" * len(header)]
    for r in rows:
        point = ", ".join(f"{k}={v}" for k, v in r["point"].items()) if names else "-"

        def rate(name: str, r: dict = r) -> str:
            return f"{r[name + '_rate']:6.1%} [{r[name + '_low']:5.1%},{r[name + '_high']:6.1%}]"

        p_clean = f"{r['clean_paired']['p_value']:.3g}" if "clean_paired" in r else ""
        p_block = f"{r['blocking_paired']['p_value']:.3g}" if "blocking_paired" in r else ""
        lines.append(
            f"{point:<{point_width}} {r['opponent']:<{opponent_width}} {r['controller']:<12} {r['trials']:>4} "
            f"{rate('blocking'):>{w}} {rate('clean'):>{w}} {rate('collision'):>{w}} {rate('overtake'):>{w}} "
            f"{p_clean:>8} {p_block:>8}"
        )
    lines.extend(fallback_lines(rows))
    races = [
        dict(r, race=f"{', '.join(f'{k}={v}' for k, v in r['point'].items()) or '-'} {r['opponent']}")
        for r in rows
        if "race_rates" in r
    ]
    if races:
        lines += ["", format_race_table(races)]
    return "\n".join(lines)


def fallback_lines(rows: list[dict]) -> list[str]:
    """A line per robot whose MPC failed in any cell (a failed solve is tracked by the shifted
    previous solution, so a trial goes on, but its result is then not the controller's alone)."""
    lines = []
    for role in ("ego", "opponent"):
        counts = [(r, r["mpc"][role]) for r in rows if r.get("mpc")]
        failed = [(r, c) for r, c in counts if c["failures"]]
        if not failed:
            continue
        solves = sum(c["solves"] for _, c in counts)
        failures = sum(c["failures"] for _, c in failed)
        worst_row, worst = max(failed, key=lambda rc: rc[1]["failures"])
        point = ", ".join(f"{k}={v}" for k, v in worst_row["point"].items()) or "-"
        lines.append(
            f"MPC fallbacks ({role}): {failures} of {solves} solves failed "
            f"({sum(c['fallback_stop'] for _, c in failed)} slow-downs) in "
            f"{sum(c['trials'] for _, c in failed)} trials of {len(failed)} cells; most in "
            f"{point} {worst_row['opponent']} {worst_row['controller']} ({worst['failures']})"
        )
    return lines


def journal_path(out: Path) -> Path:
    """The journal beside the output JSON: OUT.journal.jsonl."""
    return out.with_name(out.name + ".journal.jsonl")


def run_sweep(
    plan: SweepPlan,
    executor: Executor,
    *,
    out: Path,
    db: Path | None = None,
    chunk: int = 10,
    on_progress: Callable[[int, int], None] | None = None,
    run: bool = True,
) -> dict:
    """Run (or resume) the sweep; writes ``out`` (JSON) and returns it as a dict.

    on_progress(done, total) is called once with the journaled count, then after every trial.
    run=False only reports what the journal holds (a sweep running elsewhere, or interrupted):
    cells short of trials report the trials they have.
    """
    started = time.perf_counter()
    cells = plan.cells()
    by_key = {cell.key: cell for cell in cells}
    if not run and not journal_path(out).exists():
        raise SweepError(f"no journal {journal_path(out)} to report from")
    journal = Journal(journal_path(out), plan)
    store = CellStore(db, plan) if db is not None else None
    total = sum(cell.trials for cell in cells)
    done = sum(len(journal.trials.get(key, {})) for key in by_key)
    resumed = done
    if on_progress is not None:
        on_progress(done, total)
    try:
        if store is not None:  # cells finished before an interrupt but not yet stored
            for cell in cells:
                if len(journal.trials.get(cell.key, {})) == cell.trials:
                    store.add(cell, list(journal.trials[cell.key].values()))
        for key, summary in _stream(cells, executor, chunk, journal) if run else ():
            journal.add(key, summary)
            done += 1
            if on_progress is not None:
                on_progress(done, total)
            cell = by_key[key]
            if store is not None and len(journal.trials[key]) == cell.trials:
                store.add(cell, list(journal.trials[key].values()))
    finally:
        journal.close()
    rows = [row for row in summarise(plan, cells, journal.trials) if row["trials"]]
    trials = [
        {"point": dict(cell.point), **summary}
        for cell in cells
        for summary in sorted(journal.trials.get(cell.key, {}).values(), key=lambda s: s["seed"])
    ]
    result = {
        "config": {
            **plan.to_dict(),
            "fingerprint": plan.fingerprint,
            "executor": executor.name,
            "workers": executor.workers,
            "resumed_trials": resumed,
        },
        "rows": rows,
        "trials": trials,
        "wall_s": time.perf_counter() - started,
    }
    temporary = out.with_name(out.name + ".tmp")
    temporary.write_text(json.dumps(result, indent=1))
    temporary.replace(out)
    return result


def _stream(
    cells: list[Cell], executor: Executor, chunk: int, journal: Journal
) -> Iterator[tuple[str, dict]]:
    return run_cells(cells, executor, chunk=chunk, done=journal.done)

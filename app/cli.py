"""The ``racelab`` command line: sim, study, sweep, figures, bench, analyse, serve, replay, export."""

from __future__ import annotations

import argparse
import json
import logging
import signal
import sys
from collections.abc import Callable
from pathlib import Path

from controllers.config import Settings, SettingsError, known_settings


class CliError(Exception):
    """A problem with the command's input, reported as one line."""


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # one line, no usage dump
        sys.stderr.write(f"{self.prog}: error: {message}\n")
        raise SystemExit(2)


def int_at_least(low: int, high: int | None = None) -> Callable[[str], int]:
    """An argparse type: an integer >= ``low`` (and <= ``high``); argparse names the option."""
    wanted = f"an integer >= {low}" if high is None else f"an integer in [{low}, {high}]"

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"must be {wanted}, got {text!r}") from None
        if value < low or (high is not None and value > high):
            raise argparse.ArgumentTypeError(f"must be {wanted}, got {value}")
        return value

    return parse


def float_in(low: float, high: float) -> Callable[[str], float]:
    """An argparse type: a finite number in [low, high]."""

    def parse(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(
                f"must be a number in [{low:g}, {high:g}], got {text!r}"
            ) from None
        if not low <= value <= high:  # NaN fails too
            raise argparse.ArgumentTypeError(f"must be a number in [{low:g}, {high:g}], got {text}")
        return value

    return parse


def existing_db(text: str) -> Path:
    """An argparse type for ``--db`` of a command that needs the database to exist.

    A mistyped path must not silently become a new, empty database; ``racelab serve`` creates one.
    """
    path = Path(text)
    if not path.is_file():
        raise argparse.ArgumentTypeError(
            f"no database {path} (racelab serve --db {path} creates one; check the path)"
        )
    return path


def _settings(args: argparse.Namespace) -> Settings:
    settings = Settings()
    if args.settings_file:
        path = Path(args.settings_file)
        try:
            settings = Settings.from_dict(json.loads(path.read_text()))
        except OSError as error:
            raise CliError(f"settings file {path}: {error.strerror}") from None
        except json.JSONDecodeError as error:
            raise CliError(f"settings file {path} is not valid JSON: {error.msg}") from None
    return settings.with_overrides(args.set or [])


def _output_path(text: str | None, what: str) -> Path | None:
    if text is None:
        return None
    path = Path(text)
    if not path.parent.is_dir():
        raise CliError(f"{what} folder {path.parent} does not exist")
    return path


def _add_settings_options(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--set",
        action="append",
        metavar="SECTION.FIELD=VALUE",
        help="override a setting, e.g. --set opponent.v_max=0.65 (repeatable; see 'racelab settings')",
    )
    parser.add_argument("--settings-file", metavar="FILE", help="start from settings stored as JSON")


def _add_backend_options(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--workers", type=int_at_least(1), default=2, help="local worker processes (1: this process)"
    )
    parser.add_argument(
        "--cluster", metavar="local:N", help="run on a Dask LocalCluster of N processes (extra 'cluster')"
    )
    parser.add_argument(
        "--scheduler", metavar="tcp://HOST:8786", help="run on an existing Dask cluster (extra 'cluster')"
    )


def cmd_sim(args: argparse.Namespace) -> int:
    """One trial; prints the outcome, its time and the final gap."""
    from app.inputs.script import load_script
    from app.race.players import Workshop, parse_controller, parse_opponent
    from app.race.trace import decision_line, step_line
    from app.race.trial import Trial

    settings = _settings(args)
    spec = parse_opponent(args.opponent)
    if spec.kind == "human":
        raise CliError("a human opponent needs the server: use 'racelab serve'")
    controller = parse_controller(args.controller)
    script = load_script(spec.script) if spec.kind == "scripted" else None
    trace_path = _output_path(args.trace, "trace")
    workshop = Workshop(settings)
    trial = Trial(
        settings,
        ego=workshop.ego(controller),
        opponent=workshop.opponent(spec, script=script),
        seed=args.seed,
    )
    lines: list[dict] = []
    if trace_path is not None:

        def record(step) -> None:
            decision = step.ego_action.decision
            if decision is not None:
                lines.append(decision_line(decision, ego=before[0], opponent=before[1]))
            lines.append(step_line(step))
            before[:] = [step.ego, step.opponent]

        before = [trial.ego, trial.opponent]
        result = trial.run(on_step=record)
        with trace_path.open("w") as handle:
            header = {"type": "trial", "seed": args.seed, "controller": controller, "opponent": spec.label}
            handle.write(json.dumps({**header, "settings": settings.to_dict()}) + "\n")
            for line in lines:
                handle.write(json.dumps(line) + "\n")
    else:
        result = trial.run()
    summary = {**result.to_dict(), "controller": controller, "opponent": spec.label}
    if args.json:
        print(json.dumps(summary))
    else:
        print(
            f"{result.outcome} at {result.time_s:.1f} s, final gap {result.final_gap:+.3f} m "
            f"({controller} vs {spec.label}, seed {args.seed})"
        )
    return 0


def _executor(args: argparse.Namespace):
    from app.race.executors import ExecutorError, make_executor

    try:
        return make_executor(workers=args.workers, cluster=args.cluster, scheduler=args.scheduler)
    except ExecutorError as error:
        raise CliError(str(error)) from None


def _interrupt(signum, frame) -> None:
    raise KeyboardInterrupt


def _names(text: str) -> tuple[str, ...]:
    return tuple(name.strip() for name in text.split(",") if name.strip())


def cmd_study(args: argparse.Namespace) -> int:
    """Every opponent x controller, in parallel; prints the table and writes JSON."""
    from app.race.study import Progress, StudyPlan, format_table, run_study

    settings = _settings(args)
    out = _output_path(args.out, "output")
    plan = StudyPlan(
        opponents=_names(args.opponents),
        controllers=_names(args.controllers),
        trials=args.trials,
        seed=args.seed,
        settings=settings,
    )
    on_trial = None
    store = None
    executor = _executor(args)
    try:
        if args.db:
            from app.storage.study_sink import StudySink

            store = StudySink(Path(args.db), plan)
            on_trial = store.add
        progress = None if args.quiet else Progress(len(plan.tasks()))
        result = run_study(plan, progress=progress, on_trial=on_trial, executor=executor)
        result["config"]["executor"] = executor.name
    finally:
        executor.close()
        if store is not None:
            store.close()
    print(format_table(result["rows"]))
    print(
        f"seeds {plan.seed}..{plan.seed + plan.trials - 1}; {len(result['trials'])} trials in {result['wall_s']:.1f} s"
        f" on {executor.name}"
    )
    if out is not None:
        out.write_text(json.dumps(result, indent=1))
        print(f"wrote {out}")
    return 0


def cmd_sweep(args: argparse.Namespace) -> int:
    """A grid over settings x opponents x controllers; resumable; prints the table, writes JSON."""
    from app.race.executors import InlineExecutor
    from app.race.study import Progress
    from app.race.sweep import SweepPlan, format_table, journal_path, parse_axis, run_sweep

    settings = _settings(args)
    out = _output_path(args.out, "output")
    if args.trials < 1:
        raise CliError(f"--trials must be >= 1, got {args.trials}")
    if args.chunk < 1:
        raise CliError(f"--chunk must be >= 1, got {args.chunk}")
    plan = SweepPlan(
        axes=tuple(parse_axis(text) for text in args.grid or []),
        opponents=_names(args.opponents),
        controllers=_names(args.controllers),
        trials=args.trials,
        seed=args.seed,
        settings=settings,
        baseline=args.baseline,
    )
    cells = plan.cells()  # checks every point's settings before anything runs
    db = Path(args.db) if args.db else None
    if db is not None and not db.parent.is_dir():
        raise CliError(f"database folder {db.parent} does not exist")
    executor = _executor(args) if not args.report else InlineExecutor()
    bar: list = []
    signal.signal(signal.SIGTERM, _interrupt)  # kill PID stops a sweep as Ctrl-C does (journal intact)

    def on_progress(done: int, total: int) -> None:
        if args.quiet:
            return
        if not bar:
            bar.append(Progress(total, initial=done))
            if done:
                logging.getLogger(__name__).info("resuming: %d of %d trials journaled", done, total)
        else:
            bar[0].advance()

    try:
        result = run_sweep(
            plan, executor, out=out, db=db, chunk=args.chunk, on_progress=on_progress, run=not args.report
        )
    finally:
        executor.close()
        if bar:
            bar[0].close()
    print(format_table(result["rows"]))
    print(
        f"{len(cells)} cells, {len(result['trials'])} trials (seeds {plan.seed}..{plan.seed + plan.trials - 1}, "
        f"{result['config']['resumed_trials']} from the journal) in {result['wall_s']:.1f} s on {executor.name}"
    )
    print(f"wrote {out} (journal {journal_path(out)})")
    return 0


def cmd_figures(args: argparse.Namespace) -> int:
    """The paper's figures from a study, a sweep or a stored trial, as SVG and PNG."""
    from app.figures.cli import render_figures

    for path in render_figures(args):
        print(f"wrote {path}")
    return 0


def cmd_bench(args: argparse.Namespace) -> int:
    """Decision, MPC and whole-trial timings beside the Opti + ipopt baseline."""
    from app.bench import format_bench, format_libraries, run_bench, time_libraries

    if args.libraries:
        report = time_libraries(samples=min(args.samples, 300))
        print(json.dumps(report, indent=1) if args.json else format_libraries(report))
        return 0
    report = run_bench(samples=args.samples, trials=args.trials, quick=args.quick, settings=_settings(args))
    print(json.dumps(report, indent=1) if args.json else format_bench(report))
    return 0


def cmd_settings(args: argparse.Namespace) -> int:
    """Every setting with its default value."""
    defaults = Settings().to_dict()
    for name in known_settings():
        section, field = name.split(".")
        value = defaults[section][field]
        # as --set takes it back: a string bare (--set mpc.compiled=auto), the rest as JSON
        print(f"{name} = {value if isinstance(value, str) else json.dumps(value)}")
    return 0


ANALYSED_COLUMNS = (
    "id, participant_id, study_id, plan_index, practice, controller, opponent_kind, seed, status, outcome"
)
"""The trial columns ``racelab analyse`` reads."""


def _stored_study(db: Path) -> tuple[list[dict], list[dict]]:
    """Every trial (ANALYSED_COLUMNS) and participant (id, status) of a database, read-only."""
    import sqlite3

    from app.storage.export import open_readonly

    conn = open_readonly(db)
    conn.row_factory = sqlite3.Row
    try:
        trials = [dict(r) for r in conn.execute(f"SELECT {ANALYSED_COLUMNS} FROM trials ORDER BY id")]
        people = [dict(r) for r in conn.execute("SELECT id, status FROM participants ORDER BY id")]
    except sqlite3.DatabaseError as error:
        raise CliError(f"{db} cannot be read: {error}") from None
    finally:
        conn.close()
    return trials, people


def cmd_analyse(args: argparse.Namespace) -> int:
    """The human trials analysed by participant (app.race.human_analysis); text or JSON."""
    from app.race.human_analysis import format_comparison, format_exclusions
    from app.race.results import results

    trials, people = _stored_study(args.db)
    data = results(trials, participants=people)
    humans = sorted({r["participant_id"] for r in data["per_participant"] if r["opponent"] == "human"})
    report = {
        "database": str(args.db),
        "participants": humans,
        "excluded": data["excluded"],
        "comparisons": data["participant_analysis"],
    }
    if args.json:
        print(json.dumps(report, indent=1))
        return 0
    print(f"{args.db}: {len(humans)} human participant(s); {format_exclusions(data['excluded'])}")
    if not report["comparisons"]:
        print("no two controllers with measured human trials: nothing to compare")
    for comparison in report["comparisons"]:
        print()
        print(format_comparison(comparison))
    return 0


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of every subcommand (each documented in the README)."""
    parser = _Parser(prog="racelab", description="Level-K overtake-blocking races: simulate, study, serve.")
    parser.add_argument("-v", "--verbose", action="store_true", help="log debug messages")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)

    sim = sub.add_parser("sim", help="run one trial and print its outcome")
    sim.add_argument("--opponent", default="level1", help="level0|level1|level2|random|greedy|scripted:FILE")
    sim.add_argument("--controller", default="mixed", help="mixed|conventional|safe")
    sim.add_argument("--seed", type=int_at_least(0), default=0, help="start and randomness of the trial")
    sim.add_argument("--trace", metavar="FILE.jsonl", help="write a line per decision and per step")
    sim.add_argument("--json", action="store_true", help="print the summary as JSON")
    _add_settings_options(sim)
    sim.set_defaults(func=cmd_sim)

    study = sub.add_parser("study", help="simulate every opponent x controller and compare with the paper")
    study.add_argument("--opponents", default="level0,level1,level2,random,greedy")
    study.add_argument("--controllers", default="conventional,mixed", help="of conventional,mixed,safe")
    study.add_argument(
        "--trials", type=int_at_least(1), default=200, help="trials per cell; trial i uses seed + i"
    )
    study.add_argument("--seed", type=int_at_least(0), default=0)
    study.add_argument("--out", metavar="FILE.json", help="write config, rows and every trial as JSON")
    study.add_argument(
        "--db",
        metavar="PATH",
        type=existing_db,
        help="also store the trials in this existing SQLite file (participant 'sim')",
    )
    study.add_argument("--quiet", action="store_true", help="no progress bar")
    _add_backend_options(study)
    _add_settings_options(study)
    study.set_defaults(func=cmd_study)

    sweep = sub.add_parser("sweep", help="a grid over settings x opponents x controllers, resumable")
    sweep.add_argument(
        "--grid",
        action="append",
        metavar="SECTION.FIELD=START:STOP:STEP|V1,V2",
        help="a swept setting, e.g. opponent.v_max=0.60:0.70:0.01 or trajectory.library=3x3,5x5 (repeatable)",
    )
    sweep.add_argument("--opponents", default="level0,level1,level2,random,greedy")
    sweep.add_argument("--controllers", default="conventional,mixed,safe", help="of conventional,mixed,safe")
    sweep.add_argument("--baseline", help="controller the others are compared with (default: the first)")
    sweep.add_argument("--trials", type=int, default=200, help="trials per cell; trial i uses seed + i")
    sweep.add_argument("--seed", type=int, default=0)
    sweep.add_argument(
        "--out", metavar="FILE.json", required=True, help="results; FILE.json.journal.jsonl holds the trials"
    )
    sweep.add_argument(
        "--db", metavar="PATH", help="also store each finished cell as a study in this SQLite file"
    )
    sweep.add_argument("--chunk", type=int, default=10, help="trials per task sent to a worker")
    sweep.add_argument("--quiet", action="store_true", help="no progress bar")
    sweep.add_argument(
        "--report", action="store_true", help="run nothing: the table and JSON of what the journal holds"
    )
    _add_backend_options(sweep)
    _add_settings_options(sweep)
    sweep.set_defaults(func=cmd_sweep)

    figures = sub.add_parser("figures", help="the paper's figures from a study, a sweep or a stored trial")
    from app.figures.cli import add_arguments as add_figure_arguments

    add_figure_arguments(figures)
    figures.set_defaults(func=cmd_figures)

    bench = sub.add_parser(
        "bench", help="measure decision, MPC and trial times beside an Opti+ipopt baseline"
    )
    bench.add_argument(
        "--samples", type=int_at_least(1), default=2000, help="random states for decision and MPC timing"
    )
    bench.add_argument("--trials", type=int_at_least(1), default=5, help="60 s trials timed per variant")
    bench.add_argument("--quick", action="store_true", help="fewer samples (for a smoke test)")
    bench.add_argument("--json", action="store_true", help="print the report as JSON")
    bench.add_argument(
        "--libraries",
        action="store_true",
        help="only the decision cost of each candidate library, side by side",
    )
    _add_settings_options(bench)
    bench.set_defaults(func=cmd_bench)

    analyse = sub.add_parser("analyse", help="compare the controllers by participant on the human trials")
    analyse.add_argument("--db", metavar="PATH", type=existing_db, required=True, help="SQLite file to read")
    analyse.add_argument("--json", action="store_true", help="print the analysis as JSON")
    analyse.set_defaults(func=cmd_analyse)

    settings = sub.add_parser("settings", help="list every setting and its default")
    settings.set_defaults(func=cmd_settings)

    _add_server_commands(sub)
    return parser


def _add_server_commands(sub) -> None:
    from app.server.commands import add_commands

    add_commands(sub)


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``racelab`` script; exit 0 on success, 2 on bad input."""
    parser = build_parser()
    args = parser.parse_args(argv)
    logging.basicConfig(
        level=logging.DEBUG if args.verbose else logging.INFO, format="%(levelname)s %(name)s: %(message)s"
    )
    logging.getLogger("httpx").setLevel(logging.WARNING)  # one line per request is noise here
    try:
        return args.func(args)
    except (CliError, SettingsError, ValueError, OSError) as error:  # includes Sweep/Figure/ExecutorError
        sys.stderr.write(f"racelab {args.command}: error: {error}\n")
        return 2
    except KeyboardInterrupt:
        sys.stderr.write(f"racelab {args.command}: interrupted\n")
        return 130


if __name__ == "__main__":
    raise SystemExit(main())

"""The race commands: sim, study, sweep, figures, bench, settings, analyse and report."""

from __future__ import annotations

import argparse
import json
import logging
import signal
from pathlib import Path

from app.cli.types import CliError, int_at_least, names, output_path
from controllers.config import Settings, known_settings


def settings_of(args: argparse.Namespace) -> Settings:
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


def add_settings_options(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--set",
        action="append",
        metavar="SECTION.FIELD=VALUE",
        help="override a setting, e.g. --set opponent.v_max=0.65 (repeatable; see 'racelab settings')",
    )
    parser.add_argument("--settings-file", metavar="FILE", help="start from settings stored as JSON")


def add_backend_options(parser: argparse.ArgumentParser) -> None:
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

    settings = settings_of(args)
    if "+" in args.opponent:
        return _sim_race(args, settings)
    spec = parse_opponent(args.opponent)
    if spec.kind == "human":
        raise CliError("a human opponent needs the server: use 'racelab serve'")
    controller = parse_controller(args.controller)
    script = load_script(spec.script) if spec.kind == "scripted" else None
    trace_path = output_path(args.trace, "trace")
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


def _sim_race(args: argparse.Namespace, settings: Settings) -> int:
    """``racelab sim --opponent level1+level2``: one race against several chasers."""
    from app.race.multi import MultiTrial
    from app.race.players import Workshop, parse_controller, parse_race
    from app.race.trace import race_decision_line, race_step_line

    specs = parse_race(args.opponent)
    controller = parse_controller(args.controller)
    trace_path = output_path(args.trace, "trace")
    workshop = Workshop(settings)
    race = MultiTrial(settings, ego=workshop.ego(controller), chasers=workshop.chasers(specs), seed=args.seed)
    lines: list[dict] = []
    before = [race.ego, race.chasers]

    def record(step) -> None:
        decision = step.ego_action.decision
        if decision is not None:
            lines.append(race_decision_line(decision, ego=before[0], chasers=before[1]))
        lines.append(race_step_line(step))
        before[:] = [step.ego, step.chasers]

    result = race.run(on_step=record if trace_path is not None else None)
    if trace_path is not None:
        with trace_path.open("w") as handle:
            header = {"type": "trial", "seed": args.seed, "controller": controller, "opponent": args.opponent}
            handle.write(json.dumps({**header, "settings": settings.to_dict()}) + "\n")
            for line in lines:
                handle.write(json.dumps(line) + "\n")
    summary = {**result.to_dict(), "controller": controller, "opponent": args.opponent}
    if args.json:
        print(json.dumps(summary))
        return 0
    print(
        f"{result.outcome} at {result.time_s:.1f} s, overtaken by {result.overtaken_by} of {len(specs)}, "
        f"final gap {result.final_gap:+.3f} m ({controller} vs {args.opponent}, seed {args.seed})"
    )
    for i, chaser in enumerate(result.chasers, start=1):
        when = "" if chaser["passed_s"] is None else f", got past at {chaser['passed_s']:.1f} s"
        print(f"  chaser {i} {chaser['kind']}: {chaser['outcome']}{when}")
    return 0


def _refuse_races_in_db(opponents: tuple[str, ...], db) -> None:
    """Races against several chasers are not stored in SQLite (yet): one line, before anything runs."""
    if db and any("+" in name for name in opponents):
        raise CliError("--db stores two-robot trials only; drop --db for races against several chasers")


def _executor(args: argparse.Namespace):
    from app.race.executors import ExecutorError, make_executor

    try:
        return make_executor(workers=args.workers, cluster=args.cluster, scheduler=args.scheduler)
    except ExecutorError as error:
        raise CliError(str(error)) from None


def _interrupt(signum, frame) -> None:
    raise KeyboardInterrupt


def cmd_study(args: argparse.Namespace) -> int:
    """Every opponent x controller, in parallel; prints the table and writes JSON."""
    from app.race.study import Progress, StudyPlan, format_table, run_study

    settings = settings_of(args)
    out = output_path(args.out, "output")
    _refuse_races_in_db(names(args.opponents), args.db)
    plan = StudyPlan(
        opponents=names(args.opponents),
        controllers=names(args.controllers),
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

    settings = settings_of(args)
    out = output_path(args.out, "output")
    if args.trials < 1:
        raise CliError(f"--trials must be >= 1, got {args.trials}")
    if args.chunk < 1:
        raise CliError(f"--chunk must be >= 1, got {args.chunk}")
    _refuse_races_in_db(names(args.opponents), args.db)
    plan = SweepPlan(
        axes=tuple(parse_axis(text) for text in args.grid or []),
        opponents=names(args.opponents),
        controllers=names(args.controllers),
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
    from app.cli.figures import render_figures

    for path in render_figures(args):
        print(f"wrote {path}")
    return 0


def cmd_bench(args: argparse.Namespace) -> int:
    """Decision, MPC and whole-trial timings beside the Opti + ipopt baseline."""
    from app.bench.decisions import format_bench, format_libraries, run_bench, time_libraries

    if args.opponents is not None:
        from app.bench.decisions import format_opponent_counts, time_opponent_counts

        counts = time_opponent_counts(
            args.opponents, samples=min(args.samples, 300), settings=settings_of(args)
        )
        print(json.dumps(counts, indent=1) if args.json else format_opponent_counts(counts))
        return 0
    if args.libraries:
        report = time_libraries(samples=min(args.samples, 300))
        print(json.dumps(report, indent=1) if args.json else format_libraries(report))
        return 0
    report = run_bench(samples=args.samples, trials=args.trials, quick=args.quick, settings=settings_of(args))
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
    "id, participant_id, study_id, plan_index, practice, controller, opponent_kind, seed, status, outcome, "
    "input_health"
)
"""The trial columns ``racelab analyse`` reads."""


def _stored_study(db: Path) -> tuple[list[dict], list[dict]]:
    """Every trial (ANALYSED_COLUMNS) and participant (id, status, pilot) of a database, read-only."""
    import sqlite3

    from app.storage.readonly import open_readonly

    conn = open_readonly(db)
    conn.row_factory = sqlite3.Row
    try:
        trials = [dict(r) for r in conn.execute(f"SELECT {ANALYSED_COLUMNS} FROM trials ORDER BY id")]
        for trial in trials:  # the quality record the exclusion rules read
            trial["input_health"] = json.loads(trial["input_health"]) if trial["input_health"] else None
        columns = {r[1] for r in conn.execute("PRAGMA table_info(participants)")}
        pilot = "pilot" if "pilot" in columns else "0 AS pilot"  # before migration 0007: no pilots
        people = [dict(r) for r in conn.execute(f"SELECT id, status, {pilot} FROM participants ORDER BY id")]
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
    data = results(trials, participants=people, include_pilots=args.include_pilots)
    humans = sorted({r["participant_id"] for r in data["per_participant"] if r["opponent"] == "human"})
    report = {
        "database": str(args.db),
        "participants": humans,
        "excluded": data["excluded"],
        "rules": data["rules"],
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


def cmd_report(args: argparse.Namespace) -> int:
    """Write the study report (app.study.report) into ``--out`` and say where."""
    from app.study.report import write_report

    path = write_report(args.db, Path(args.out))
    print(f"wrote {path} (figures in {path.parent / 'figures'})")
    return 0

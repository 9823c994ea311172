"""The server's subcommands of ``racelab``: serve, rehearse, replay, bench-server, export, token."""

from __future__ import annotations

import argparse
import faulthandler
import json
import logging
from pathlib import Path

log = logging.getLogger(__name__)


def add_commands(sub) -> None:
    """Register serve, rehearse, replay, bench-server, export and token on the CLI's subparsers."""
    from app.cli.settings_options import add_settings_options
    from app.cli.types import existing_db, float_in, int_at_least
    from app.server.config import ServerSettings

    nice_steps = int_at_least(0, 19)  # below the server's own priority
    serve = sub.add_parser("serve", help="run the live race server (FastAPI + uvicorn, Viser)")
    add_settings_options(serve, ServerSettings)  # one option per setting, stated in app.server.config
    serve.set_defaults(func=cmd_serve)

    rehearse = sub.add_parser(
        "rehearse",
        help="a dry run of a study: scripted participants of spread skills through a real server, then its report",
    )
    rehearse.add_argument(
        "--out", metavar="DIR", required=True, help="folder for report.html and figures/ (created if missing)"
    )
    rehearse.add_argument(
        "--participants", type=int_at_least(1, 99), default=10, help="scripted participants (default 10)"
    )
    rehearse.add_argument(
        "--seed",
        type=int_at_least(0),
        default=0,
        help="seed of their skills, driving and answers (default 0)",
    )
    rehearse.add_argument(
        "--protocol",
        metavar="FILE",
        help="study protocol (default app/study/templates/blocked_two_controllers.yaml)",
    )
    rehearse.add_argument(
        "--questionnaires",
        metavar="FILE|NAMES|none",
        default="nasa-tlx,robot",
        help="as racelab serve --questionnaires (default nasa-tlx,robot; none: none asked)",
    )
    rehearse.add_argument("--consent", metavar="FILE", help="consent text (default the shipped template)")
    rehearse.add_argument(
        "--db",
        metavar="PATH",
        help="the fresh SQLite file to make (default DIR/rehearsal.db; must not exist)",
    )
    rehearse.add_argument(
        "--concurrent",
        type=int_at_least(1, 40),
        default=10,
        help="participants racing at once (default 10)",
    )
    rehearse.add_argument(
        "--tick-pause-ms",
        type=float_in(10, 1000),
        default=10.0,
        help="real time between two simulated ticks [ms] (default 10: 100 states a second, under the "
        "socket's 120 messages a second)",
    )
    rehearse.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="SECTION.FIELD=VALUE",
        help="override an algorithm setting on the server, e.g. trial.duration_s=30 (repeatable)",
    )
    rehearse.set_defaults(func=cmd_rehearse)

    replay = sub.add_parser("replay", help="race a stored human trial's inputs against another controller")
    replay.add_argument("trial_id", type=int, help="id of the stored trial")
    replay.add_argument("--controller", default="mixed", help="mixed|conventional")
    replay.add_argument("--db", type=existing_db, default="data/racelab.db", help="SQLite file")
    replay.add_argument("--json", action="store_true", help="print the summary as JSON")
    replay.set_defaults(func=cmd_replay)

    load = sub.add_parser(
        "bench-server", help="load benchmark: many live sessions at once against a real racelab serve"
    )
    load.add_argument("--sessions", type=int, default=10, help="participants racing at once (default 10)")
    load.add_argument("--seconds", type=float, default=30.0, help="real time to race [s] (default 30)")
    load.add_argument("--input-hz", type=float, default=60.0, help="input messages per participant [Hz]")
    load.add_argument("--no-viser", action="store_true", help="run the server without the Viser view")
    load.add_argument(
        "--observers", type=int, default=0, help="experimenter Viser observers per session (default 0)"
    )
    load.add_argument(
        "--client-nice",
        type=nice_steps,
        default=0,
        help="run the benchmark's own clients (the pages and Viser clients of other machines in a lab) "
        "this many nice steps below the server, 0..19 (default 0)",
    )
    load.add_argument(
        "--view-nice",
        type=nice_steps,
        default=0,
        help="racelab serve --view-nice of the server under test (default 0)",
    )
    load.add_argument(
        "--oversized",
        type=int_at_least(0, 64),
        default=0,
        metavar="N",
        help="N sockets of one more participant send 15 MiB frames over the second half; the report "
        "compares the racing sessions' lateness before and during (default 0: no attack)",
    )
    load.add_argument(
        "--shared",
        type=int_at_least(0, 3),
        default=0,
        metavar="N",
        help="race the sessions in shared races of N participants each (2 or 3; --sessions a multiple "
        "of N), one race after another per group (default 0: every session races alone)",
    )
    load.add_argument("--json", action="store_true", help="print the report as JSON")
    load.set_defaults(func=cmd_bench_server)

    view = sub.add_parser(
        "bench-view",
        help="view benchmark: frame rates and steering latency of the participant page in chromium",
    )
    view.add_argument("--seconds", type=float, default=40.0, help="race time per run [s] (default 40)")
    view.add_argument("--substeps", type=int, default=10, help="sub-steps of the second setting (default 10)")
    view.add_argument(
        "--view-nice",
        type=nice_steps,
        default=0,
        help="racelab serve --view-nice of the servers under test, 0..19 (default 0; the browser runs on "
        "the same host, as a participant's does when the server is their own machine)",
    )
    view.add_argument("--json", action="store_true", help="print the report as JSON")
    view.set_defaults(func=cmd_bench_view)

    export = sub.add_parser("export", help="write participants, trials, ticks and decisions as CSV or JSON")
    export.add_argument("--db", default="data/racelab.db", help="SQLite file (default data/racelab.db)")
    export.add_argument("--format", choices=("csv", "json"), default="csv", help="file format (default csv)")
    export.add_argument("--out", required=True, metavar="DIR", help="existing folder to write the files into")
    export.add_argument(
        "--tables",
        metavar="T1,T2",
        help="only these tables (participants,plans,studies,trials,ticks,decisions)",
    )
    export.set_defaults(func=cmd_export)

    token = sub.add_parser("token", help="make a new experimenter token (the old one stops working)")
    token.add_argument(
        "--db",
        type=existing_db,
        default="data/racelab.db",
        help="existing SQLite file (racelab serve makes one)",
    )
    token.set_defaults(func=cmd_token)


def cmd_serve(args: argparse.Namespace) -> int:
    """Run uvicorn on the app until interrupted."""
    import uvicorn

    from app.cli.settings_options import settings_from_args
    from app.server.config import ServerSettings
    from app.server.main import UVICORN_OPTIONS, create_app
    from app.server.tls import check_tls, uvicorn_tls_options
    from controllers.config import Settings

    faulthandler.enable()  # a fatal signal (SIGBUS from a truncated -shm file) leaves its traceback in the log
    Settings().with_overrides(getattr(args, "settings_overrides", []))  # fail fast on a bad override
    config = settings_from_args(args, ServerSettings)
    if config.tls_cert is not None and config.tls_key is not None:
        check_tls(config.tls_cert, config.tls_key)
    _check_port_free(config.host, config.port)  # before the database or a token is made
    if not config.db.is_file():
        print(f"racelab: creating a new database {config.db}", flush=True)
    app = create_app(config)  # reads the consent file: ValueError (exit 2) when it is unusable
    print(
        f"racelab: serving on {config.scheme}://{config.host}:{config.port} (database {config.db})",
        flush=True,
    )
    tls = uvicorn_tls_options(config.tls_cert, config.tls_key)
    uvicorn.run(app, host=config.host, port=config.port, log_level="info", **UVICORN_OPTIONS, **tls)
    return 0


def cmd_rehearse(args: argparse.Namespace) -> int:
    """Run the rehearsal (app.study.rehearsal), progress on stderr; print what it did."""
    import sys

    from app.study.rehearsal import TEMPLATE, RehearsalOptions, run_rehearsal

    if not args.verbose:  # the progress lines say what happens; the store's start-up notes are noise
        logging.getLogger("app.storage").setLevel(logging.WARNING)

    out = Path(args.out)
    questionnaires = None if args.questionnaires.strip().lower() == "none" else args.questionnaires
    options = RehearsalOptions(
        out=out,
        db=Path(args.db) if args.db else out / "rehearsal.db",
        protocol=Path(args.protocol) if args.protocol else TEMPLATE,
        questionnaires=questionnaires,
        consent=Path(args.consent) if args.consent else None,
        participants=args.participants,
        seed=args.seed,
        concurrent=args.concurrent,
        settings_overrides=tuple(args.set),
        tick_pause_ms=args.tick_pause_ms,
    )
    summary = run_rehearsal(
        options, progress=lambda text: print(f"rehearse: {text}", file=sys.stderr, flush=True)
    )
    minutes, seconds = divmod(round(summary.seconds), 60)
    print(
        f"rehearsed {len(summary.participants)} participants: {summary.trials} trials, {summary.answers} "
        f"answers in {minutes} min {seconds:02d} s; database {options.db}; wrote {summary.report}"
    )
    return 0


def _check_port_free(host: str, port: int) -> None:
    """ValueError naming --port when ``host:port`` cannot be bound (another server has it)."""
    import socket

    if port == 0:
        return
    with socket.socket() as probe:
        probe.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            probe.bind((host, port))
        except OSError as error:
            raise ValueError(f"--port {port}: cannot listen on {host}:{port} ({error.strerror})") from None


def recorded_script(ticks: list[dict], dt: float):
    """The human's inputs of stored ticks as a script: the input used at step k from time k * dt
    [s], or, for a sub-stepped trial, sub-step i's input from k * dt + i * dt / N."""
    from controllers.human import InputScript

    times, values = [], []
    for tick in ticks:
        substeps = tick.get("substep_inputs")
        if substeps:
            n = len(substeps)
            for i, inputs in enumerate(substeps):
                times.append(tick["step"] * dt + i * dt / n)
                values.append(inputs)
        else:
            times.append(tick["step"] * dt)
            values.append([tick["steering"], tick["throttle"], tick["brake"]])
    columns = list(zip(*values, strict=True))
    return InputScript(t=times, steering=columns[0], throttle=columns[1], brake=columns[2])


def cmd_replay(args: argparse.Namespace) -> int:
    """Re-run a stored trial's recorded inputs (same seed and settings) against ``--controller``."""
    from app.race.multi import MultiTrial
    from app.race.players import Workshop, parse_controller, parse_live_race, parse_opponent
    from app.race.trial import Trial
    from app.storage.store import Store
    from controllers.config import Settings

    controller = parse_controller(args.controller)
    path = Path(args.db)
    store = Store(path)
    try:
        trial_row = store.get_trial(args.trial_id)
        if trial_row is None:
            raise ValueError(f"no trial {args.trial_id} in {path}")
        ticks = [t for t in store.ticks(args.trial_id) if t["steering"] is not None]
    finally:
        store.close()
    if not ticks:
        raise ValueError(f"trial {args.trial_id} has no recorded human inputs")
    settings = Settings.from_dict(_json(trial_row["settings"]))
    dt = settings.trial.dt
    script = recorded_script(ticks, dt)
    workshop = Workshop(settings)
    replayed = workshop.opponent(parse_opponent("scripted:replay"), script=script)
    ego, seed, race = workshop.ego(controller), int(trial_row["seed"]), trial_row["opponent_kind"]
    if "+" in race:  # the participant's inputs among the same simulated chasers
        chasers = workshop.live_chasers(parse_live_race(race), [replayed])
        result = MultiTrial(settings, ego=ego, chasers=chasers, seed=seed).run()
    else:
        result = Trial(settings, ego=ego, opponent=replayed, seed=seed).run()
    summary = {
        **result.to_dict(),
        "replayed_trial": args.trial_id,
        "controller": controller,
        "original_controller": trial_row["controller"],
        "original_outcome": trial_row["outcome"],
    }
    if args.json:
        print(json.dumps(summary))
    else:
        print(
            f"trial {args.trial_id} ({trial_row['controller']}: {trial_row['outcome']}) replayed against "
            f"{controller}: {result.outcome} at {result.time_s:.1f} s, final gap {result.final_gap:+.3f} m"
        )
        for number, chaser in enumerate(getattr(result, "chasers", []), start=1):
            passed = f" at {chaser['passed_s']:.1f} s" if chaser["passed_s"] is not None else ""
            print(f"  chaser {number} ({chaser['kind']}): {chaser['outcome']}{passed}")
    return 0


def cmd_bench_server(args: argparse.Namespace) -> int:
    """Run the load benchmark and print its report."""
    from app.bench.server_load import format_load_bench, run_load_bench

    if not 0 <= args.observers <= 4:
        raise ValueError(f"--observers must be 0..4, got {args.observers}")
    if not 1 <= args.sessions <= 100:
        raise ValueError(f"--sessions must be 1..100, got {args.sessions}")
    if not 1 <= args.seconds <= 3600:
        raise ValueError(f"--seconds must be 1..3600, got {args.seconds}")
    if not 1 <= args.input_hz <= 60:
        raise ValueError(
            f"--input-hz must be 1..60 (the socket's limit is 120 messages/s), got {args.input_hz}"
        )
    if args.shared == 1 or (args.shared and args.sessions % args.shared):
        raise ValueError(
            f"--shared must be 2 or 3 and divide --sessions ({args.sessions}), got {args.shared}"
        )
    report = run_load_bench(
        shared=args.shared,
        client_nice=args.client_nice,
        view_nice=args.view_nice,
        oversized=args.oversized,
        sessions=args.sessions,
        seconds=args.seconds,
        input_hz=args.input_hz,
        viser=not args.no_viser,
        observers=args.observers,
        progress=None if args.json else lambda text: print(f"bench-server: {text}", flush=True),
    )
    print(json.dumps(report, indent=1) if args.json else format_load_bench(report))
    return 0


def cmd_bench_view(args: argparse.Namespace) -> int:
    """Drive the participant page in chromium against real servers; print what it showed."""
    import sys

    from app.bench.view import format_view_bench, run_view_bench

    if args.seconds < 10:
        raise ValueError("--seconds must be at least 10 (a run needs 20 steering inputs)")
    if not 2 <= args.substeps <= 50:
        raise ValueError("--substeps must be in 2..50")
    report = run_view_bench(
        seconds=args.seconds,
        substeps=args.substeps,
        view_nice=args.view_nice,
        progress=lambda text: print(text, file=sys.stderr),
    )
    print(json.dumps(report, indent=2) if args.json else format_view_bench(report))
    return 0


def cmd_export(args: argparse.Namespace) -> int:
    """Write every exported table, the data dictionary and export_info.json into ``--out``."""
    from app.race.export import export_to_folder

    tables = [t.strip() for t in args.tables.split(",") if t.strip()] if args.tables is not None else None
    summary = export_to_folder(Path(args.db), Path(args.out), fmt=args.format, tables=tables)
    rows = ", ".join(f"{table} {count}" for table, count in summary.rows.items())
    print(f"wrote {len(summary.files)} files to {args.out} ({rows} rows)")
    return 0


def cmd_token(args: argparse.Namespace) -> int:
    """Print a new experimenter token."""
    from app.storage.store import Store

    store = Store(Path(args.db))
    try:
        print(store.reset_experimenter_token())
    finally:
        store.close()
    return 0


def _json(value):
    return json.loads(value) if isinstance(value, str) else value

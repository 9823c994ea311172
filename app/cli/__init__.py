"""The ``racelab`` command line: sim, study, sweep, figures, bench, analyse, report, serve, replay, export.

One package at the top: the argument types (``types``), the race commands (``race``), the
server's (``server``) and the figures' (``figures``); every module here imports the types, none
the package above it.
"""

from __future__ import annotations

import argparse
import logging
import sys

from app.cli.race import (
    add_backend_options,
    add_settings_options,
    cmd_analyse,
    cmd_bench,
    cmd_figures,
    cmd_report,
    cmd_settings,
    cmd_sim,
    cmd_study,
    cmd_sweep,
)
from app.cli.types import CliError, OneLineParser, existing_db, int_at_least
from controllers.config import SettingsError


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of every subcommand (each documented in app/cli/README.md)."""
    parser = OneLineParser(
        prog="racelab", description="Level-K overtake-blocking races: simulate, study, serve."
    )
    parser.add_argument("-v", "--verbose", action="store_true", help="log debug messages")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=OneLineParser)

    sim = sub.add_parser("sim", help="run one trial and print its outcome")
    sim.add_argument("--opponent", default="level1", help="level0|level1|level2|random|greedy|scripted:FILE")
    sim.add_argument("--controller", default="mixed", help="mixed|conventional|safe")
    sim.add_argument("--seed", type=int_at_least(0), default=0, help="start and randomness of the trial")
    sim.add_argument("--trace", metavar="FILE.jsonl", help="write a line per decision and per step")
    sim.add_argument("--json", action="store_true", help="print the summary as JSON")
    add_settings_options(sim)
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
    add_backend_options(study)
    add_settings_options(study)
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
    add_backend_options(sweep)
    add_settings_options(sweep)
    sweep.set_defaults(func=cmd_sweep)

    figures = sub.add_parser("figures", help="the paper's figures from a study, a sweep or a stored trial")
    from app.cli.figures import add_arguments as add_figure_arguments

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
    bench.add_argument(
        "--opponents",
        type=int_at_least(2, 3),
        metavar="N",
        help="only the ego's decision time against 1..N chasers (2 or 3), side by side",
    )
    add_settings_options(bench)
    bench.set_defaults(func=cmd_bench)

    analyse = sub.add_parser("analyse", help="compare the controllers by participant on the human trials")
    analyse.add_argument("--db", metavar="PATH", type=existing_db, required=True, help="SQLite file to read")
    analyse.add_argument("--json", action="store_true", help="print the analysis as JSON")
    analyse.add_argument(
        "--include-pilots", action="store_true", help="count pilot participants' trials (left out by default)"
    )
    analyse.set_defaults(func=cmd_analyse)

    report = sub.add_parser(
        "report", help="write a human study's methods and results as one offline HTML file"
    )
    report.add_argument("--db", metavar="PATH", type=existing_db, required=True, help="SQLite file to read")
    report.add_argument(
        "--out", metavar="DIR", required=True, help="folder for report.html and figures/ (created if missing)"
    )
    report.set_defaults(func=cmd_report)

    settings = sub.add_parser("settings", help="list every setting and its default")
    settings.set_defaults(func=cmd_settings)

    _add_server_commands(sub)
    return parser


def _add_server_commands(sub) -> None:
    from app.cli.server import add_commands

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

"""``racelab figures``: which figures to draw from which source, and where to write them."""

from __future__ import annotations

import argparse
import json
from collections import defaultdict
from pathlib import Path


class FigureError(ValueError):
    """A source that cannot be drawn (one line for the command line)."""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The options of ``racelab figures``."""
    source = parser.add_mutually_exclusive_group(required=True)
    source.add_argument(
        "--study", metavar="FILE.json", help="a 'racelab study --out' file: the result figure"
    )
    source.add_argument("--sweep", metavar="FILE.json", help="a 'racelab sweep --out' file: the sweep curves")
    source.add_argument("--study-id", type=int, metavar="N", help="a study stored in --db: the result figure")
    source.add_argument(
        "--trial", type=int, metavar="ID", help="a trial stored in --db: belief and case figures"
    )
    source.add_argument(
        "--sim",
        metavar="OPPONENT:CONTROLLER:SEED",
        help="run one trial (with --set) for the belief and case figures",
    )
    parser.add_argument("--db", metavar="PATH", help="the SQLite file of --study-id and --trial")
    parser.add_argument(
        "--out", metavar="DIR", required=True, help="existing folder for the SVG and PNG files"
    )
    parser.add_argument("--name", help="file name stem (default: from the source)")
    parser.add_argument("--decisions", help="decision indices shown in the case figure, e.g. 5,12,20")
    parser.add_argument("--formats", default="svg,png", help="file types to write (svg, png, pdf)")
    parser.add_argument("--set", action="append", metavar="SECTION.FIELD=VALUE", help="settings of --sim")


def _read_json(path: str) -> dict:
    if path.endswith(".journal.jsonl"):
        sweep = path[: -len(".journal.jsonl")]
        raise FigureError(
            f"{path} is a sweep's journal (a trial a line): give its JSON, {sweep} "
            f"('racelab sweep --report --out {sweep}' with the sweep's options writes it again)"
        )
    try:
        data = json.loads(Path(path).read_text())
    except OSError as error:
        raise FigureError(f"{path}: {error.strerror}") from None
    except json.JSONDecodeError as error:
        raise FigureError(f"{path} is not valid JSON: {error.msg}") from None
    if not isinstance(data, dict) or not isinstance(data.get("rows"), list):
        raise FigureError(f"{path} holds no result rows (not a study or sweep output)")
    return data


def _cells_from_trials(trials: list[dict]) -> list[dict]:
    cells: dict[tuple[str, str], dict] = defaultdict(
        lambda: {"trials": 0, "blocked": 0, "collision": 0, "overtaken": 0}
    )
    for trial in trials:
        if trial.get("status") != "finished" or trial.get("outcome") not in (
            "blocked",
            "collision",
            "overtaken",
        ):
            continue
        row = cells[(trial["opponent_kind"], trial["controller"])]
        row.update(opponent=trial["opponent_kind"], controller=trial["controller"])
        row["trials"] += 1
        row[trial["outcome"]] += 1
    return list(cells.values())


def _store(db: str | None):
    from app.storage.store import Store

    if not db or not Path(db).is_file():
        raise FigureError(f"--study-id and --trial need an existing --db file (got {db!r})")
    return Store(Path(db), abort_running=False)


def _trial_rows(args: argparse.Namespace) -> tuple[list[dict], list[dict], str, dict]:
    """(ticks, decisions, title, settings) of --trial or --sim."""
    from app.race.telemetry import Recomputer, can_recompute

    if args.trial is not None:
        store = _store(args.db)
        try:
            trial = store.get_trial(args.trial)
            if trial is None:
                raise FigureError(f"no trial {args.trial} in {args.db}")
            person = store.get_participant(trial["participant_id"]) or {}
            if person.get("status") == "withdrawn":  # out of every result and figure
                raise FigureError(
                    f"trial {args.trial} is of participant {trial['participant_id']}, who withdrew: "
                    "their trials are in no result or figure"
                )
            ticks, decisions = store.ticks(args.trial), store.decisions(args.trial)
        finally:
            store.close()
        if not ticks and can_recompute(trial):
            again = Recomputer().recompute(trial)
            ticks, decisions = again.ticks, again.decisions
        if not ticks or not decisions:
            raise FigureError(f"trial {args.trial} has no telemetry to draw")
        title = f"trial {args.trial}: {trial['controller']} vs {trial['opponent_kind']}, seed {trial['seed']}"
        return ticks, decisions, title, trial.get("settings") or {}
    from controllers.config import Settings

    parts = args.sim.split(":")
    if len(parts) != 3 or not parts[2].lstrip("-").isdigit():
        raise FigureError(f"--sim {args.sim!r}: expected OPPONENT:CONTROLLER:SEED, e.g. level1:mixed:3")
    settings = Settings().with_overrides(args.set or [])
    trial = {
        "opponent_kind": parts[0],
        "controller": parts[1],
        "seed": int(parts[2]),
        "settings": settings.to_dict(),
    }
    if not can_recompute(trial):
        raise FigureError(f"--sim: opponent {parts[0]!r} cannot be simulated")
    again = Recomputer().recompute(trial)
    title = f"{parts[1]} vs {parts[0]}, seed {parts[2]} ({again.outcome} at {again.time_s:.1f} s)"
    return again.ticks, again.decisions, title, settings.to_dict()


def render_figures(args: argparse.Namespace) -> list[Path]:
    """Draw what the arguments ask for; returns the written files."""
    from app.figures import plots  # matplotlib: loaded by this command only
    from app.race.study import PAPER_BLOCKING_RATE

    out = Path(args.out)
    if not out.is_dir():
        raise FigureError(f"--out folder {out} does not exist")
    formats = tuple(f.strip() for f in args.formats.split(",") if f.strip())
    if not formats or any(f not in ("svg", "png", "pdf") for f in formats):
        raise FigureError(f"--formats {args.formats!r}: choose from svg, png, pdf")
    written: list[Path] = []
    if args.study is not None:
        rows = _read_json(args.study)["rows"]
        stem = args.name or Path(args.study).stem
        written += plots.save(
            plots.result_figure(rows, paper=PAPER_BLOCKING_RATE), out / f"{stem}_result", formats
        )
    elif args.study_id is not None:
        store = _store(args.db)
        try:
            if store.get_study(args.study_id) is None:
                raise FigureError(f"no study {args.study_id} in {args.db}")
            rows = _cells_from_trials(store.list_trials(study_id=args.study_id))
        finally:
            store.close()
        if not rows:
            raise FigureError(f"study {args.study_id} has no finished trials")
        stem = args.name or f"study{args.study_id}"
        figure = plots.result_figure(rows, paper=PAPER_BLOCKING_RATE, title=f"study {args.study_id}")
        written += plots.save(figure, out / f"{stem}_result", formats)
    elif args.sweep is not None:
        rows = _read_json(args.sweep)["rows"]
        figures = plots.sweep_figures(rows)
        if not figures:
            raise FigureError(f"{args.sweep} sweeps no setting: nothing to plot against")
        stem = args.name or Path(args.sweep).stem
        for axis, figure in figures.items():
            written += plots.save(figure, out / f"{stem}_{axis.replace('.', '_')}", formats)
    else:
        ticks, decisions, title, settings = _trial_rows(args)
        stem = args.name or (f"trial{args.trial}" if args.trial is not None else args.sim.replace(":", "_"))
        if args.decisions:
            try:
                at = [int(v) for v in args.decisions.split(",") if v.strip()]
            except ValueError:
                raise FigureError(f"--decisions {args.decisions!r}: expected indices like 5,12,20") from None
        else:
            at = sorted({round(i * (len(decisions) - 1) / 3) for i in range(4)})
        track = settings.get("track", {})
        written += plots.save(plots.belief_figure(decisions, title=title), out / f"{stem}_belief", formats)
        case = plots.case_figure(
            ticks,
            decisions,
            at=at,
            size=track.get("robot_size", 0.3),
            track=(track.get("y_min", 0.65), track.get("y_max", 2.35)),
            title=title,
        )
        written += plots.save(case, out / f"{stem}_case", formats)
    return written

"""``racelab report``: one offline HTML file of a human study, for its methods and results.

``write_report(db, out)`` reads the database read-only (``app.storage.readonly.open_readonly``),
computes the results as the dashboard does (``app.race.results.results``: the same exclusions,
the same participant-level analysis) and writes ``out/report.html`` (inline CSS, no script, no
network) with its figures beside it in ``out/figures/`` as SVG and PNG (the HTML shows the SVG by
relative link). The page is a sequence of sections (``SECTIONS``): each is a function of the
``StudyData`` that returns its HTML and may save figures; a new one (questionnaires, the study
protocol) is one more function in that tuple. Simulated trials (participant 'sim') are not part
of a human study's report.
"""

from __future__ import annotations

import html
import json
import sqlite3
from collections import Counter, defaultdict
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from app.race.exclusion import SHARE_RULES, ExclusionRules
from app.race.results import results
from app.storage.readonly import UnreadableDatabase, open_readonly
from app.storage.store import utc_now
from app.storage.study_sink import current_code_version

REPORT_FILE = "report.html"
"""The report's file name in the output folder."""

FIGURES_DIR = "figures"
"""Folder beside the report that holds its figures (SVG and PNG)."""

TRIAL_JSON = ("settings", "input_health", "mpc")
"""Trial columns read as JSON."""


class ReportError(ValueError):
    """The report cannot be written: an unreadable database or an output folder it cannot write."""


@dataclass
class StudyData:
    """What every section reads: the database path, its human participants (with plans) and
    trials (JSON parsed), the results computed from them, and where figures go."""

    db: Path
    participants: list[dict[str, Any]]
    trials: list[dict[str, Any]]
    results: dict[str, Any]
    figures: Path
    saved: list[Path] = field(default_factory=list)

    def figure(self, figure: Any, name: str, alt: str) -> str:
        """Save a matplotlib figure as ``figures/name.svg`` and ``.png``; its HTML (the SVG linked)."""
        from app.figures.plots import save

        self.saved += save(figure, self.figures / name)
        return (
            f'<figure><img src="{FIGURES_DIR}/{name}.svg" alt="{_e(alt)}">'
            f'<figcaption>{_e(alt)} (<a href="{FIGURES_DIR}/{name}.png">PNG</a>)</figcaption></figure>'
        )


def _e(value: Any) -> str:
    return html.escape("" if value is None else str(value))


def _pct(value: float | None, sign: bool = False) -> str:
    if value is None:
        return "–"
    return f"{100 * value:+.1f} %" if sign else f"{100 * value:.1f} %"


def _p(test: Mapping[str, Any]) -> str:
    if not test.get("estimable", True) or test.get("p_value") is None:
        return _e(test.get("reason") or "–")
    p = test["p_value"]
    return f"{p:.2e}" if p < 0.001 else f"{p:.4f}"


def _table(head: Iterable[str], rows: Iterable[Iterable[str]], *, role: str = "") -> str:
    """An HTML table; cells are HTML already (escape what is text)."""
    attr = f' data-role="{role}"' if role else ""
    names = list(head)
    thead = "<thead><tr>" + "".join(f"<th>{h}</th>" for h in names) + "</tr></thead>" if any(names) else ""
    out = [f"<table{attr}>{thead}<tbody>"]
    out += ["<tr>" + "".join(f"<td>{c}</td>" for c in row) + "</tr>" for row in rows]
    return "\n".join(out) + "</tbody></table>"


# ------------------------------------------------------------------------------ reading
def read_study(db: Path) -> tuple[list[dict[str, Any]], list[dict[str, Any]]]:
    """The human participants (each with its ``plan``) and their trials, read-only, in id order.

    ReportError for a file that is not a RaceLab database."""
    try:
        conn = open_readonly(db)
    except UnreadableDatabase as error:
        raise ReportError(str(error)) from None
    conn.row_factory = sqlite3.Row
    try:
        conn.execute("BEGIN")  # one snapshot
        people = [
            dict(r)
            for r in conn.execute(
                "SELECT id, status, input_source, plan_position, created_at FROM participants "
                "WHERE id != 'sim' ORDER BY created_at, id"
            )
        ]
        plans = {r["participant_id"]: dict(r) for r in conn.execute("SELECT * FROM plans")}
        trials = [
            dict(r) for r in conn.execute("SELECT * FROM trials WHERE participant_id != 'sim' ORDER BY id")
        ]
    except sqlite3.DatabaseError as error:
        raise ReportError(f"{db} cannot be read: {error}") from None
    finally:
        conn.close()
    for person in people:
        plan = plans.get(person["id"])
        if plan is not None:
            plan["trials"] = json.loads(plan["trials"])
        person["plan"] = plan
    for trial in trials:
        for column in TRIAL_JSON:
            trial[column] = json.loads(trial[column]) if trial.get(column) else None
    return people, trials


# ------------------------------------------------------------------------------ sections
def design_section(data: StudyData) -> str:
    """Controllers, opponent, plans (practice, measured trials per controller, order), trial length."""
    plans = [p["plan"] for p in data.participants if p["plan"]]
    controllers: list[str] = []
    for plan in plans:
        for item in plan["trials"]:
            if not item["practice"] and item["controller"] not in controllers:
                controllers.append(item["controller"])
    shapes = Counter((p["practice_count"], p["trials_per_controller"], len(p["trials"])) for p in plans)
    firsts = Counter(p["first"] for p in plans if p.get("first"))
    settings = _common_settings(data.trials)
    trial = settings.get("trial", {}) if settings else {}
    rows = [
        ("Ego controllers compared", _e(", ".join(controllers) or "none planned")),
        ("Opponent", "the participant (a human driving the opponent robot)"),
        (
            "Plans",
            "<br>".join(
                f"{n} participant(s): {practice} practice, then {per} measured trial(s) per controller "
                f"({total} in all)"
                for (practice, per, total), n in sorted(shapes.items())
            )
            or "none",
        ),
        (
            "Order (counterbalancing)",
            _e(", ".join(f"{c} first: {n}" for c, n in sorted(firsts.items())) or "–")
            + f"; {_e(_orders(plans))}, each start seed raced once per controller",
        ),
        ("Trial", _e(f"{trial.get('duration_s', '–')} s at dt {trial.get('dt', '–')} s") if trial else "–"),
    ]
    return _table(("", ""), rows, role="design")


def participants_section(data: StudyData) -> str:
    """Counts by status, then each participant's trials: stored, counted, left out and why."""
    counts = data.results["participants"]
    excluded = data.results["excluded"]
    lines = [
        "<p>"
        + _e(f"{sum(counts.values())} participant(s): ")
        + ", ".join(f'<span data-status="{_e(s)}">{n} {_e(s)}</span>' for s, n in counts.items())
        + ". A withdrawn participant's trials are kept in the database and export (marked) and never "
        "counted; a deleted participant's data is erased and only their tombstone (id, plan, status) is "
        "left.</p>"
    ]
    reasons: dict[str, Counter] = defaultdict(Counter)
    for item in excluded["by_trial"]:
        reasons[item["participant_id"]][item["reason"]] += 1
    stored = Counter(t["participant_id"] for t in data.trials)
    counted = Counter(r["participant_id"] for r in _counted(data))
    rows = []
    for person in data.participants:
        pid = person["id"]
        plan = person["plan"] or {"trials": []}
        why = ", ".join(f"{r} {n}" for r, n in sorted(reasons[pid].items())) or "–"
        rows.append(
            (
                _e(pid),
                _e(person["status"]),
                _e(f"{person['plan_position']} / {len(plan['trials'])}"),
                f'<span data-stored="{_e(pid)}">{stored[pid]}</span>',
                f'<span data-counted="{_e(pid)}">{counted[pid]}</span>',
                _e(why),
            )
        )
    lines.append(_table(("Participant", "Status", "Plan done", "Trials stored", "Counted", "Left out"), rows))
    lines.append(f'<p data-role="exclusions">{_e(_exclusion_line(excluded))}</p>')
    return "\n".join(lines)


def analysis_section(data: StudyData) -> str:
    """The participant-level comparisons (``human_analysis``): rates, summary, tests, paired plot."""
    comparisons = data.results["participant_analysis"]
    if not comparisons:
        return "<p>No two controllers with counted human trials: nothing to compare.</p>"
    from app.figures.plots import paired_figure

    out = [
        "<p>The participant is the unit: each participant's rate under each controller, the "
        "difference second − first, the exact Wilcoxon signed-rank and sign tests, and a GEE logistic "
        "model of the outcome on controller and plan position clustered on participant (exchangeable, "
        "Mancl-DeRouen bias-reduced covariance, t reference). The pooled McNemar test treats trials "
        "as independent and is shown for comparison only.</p>"
    ]
    for c in comparisons:
        first, second, metric = c["first"], c["second"], c["metric"]
        key = f"{metric}_{first}_{second}"
        rows = [
            (
                _e(r["participant_id"]),
                f'<span data-cell="{_e(key)}:{_e(r["participant_id"])}:first">'
                f"{_pct(r['first']['rate'])} ({r['first']['count']}/{r['first']['n']})</span>",
                f'<span data-cell="{_e(key)}:{_e(r["participant_id"])}:second">'
                f"{_pct(r['second']['rate'])} ({r['second']['count']}/{r['second']['n']})</span>",
                _pct(r["difference"], sign=True),
            )
            for r in c["participants"]
        ]
        s = c["summary"]
        mean, median = s["difference_mean"], s["difference_median"]
        tests = {t["method"]: t for t in c["tests"]}
        gee = tests["gee_logistic"]
        odds = (
            f"{gee['odds_ratio']:.3g} [{gee['ci_low']:.3g}, {gee['ci_high']:.3g}]"
            if gee["estimable"]
            else "–"
        )
        pooled = c.get("pooled") or {}
        test_rows = [
            (
                "Wilcoxon signed-rank (exact)",
                f"n {tests['wilcoxon_signed_rank']['n']}",
                _p(tests["wilcoxon_signed_rank"]),
            ),
            (
                "Sign test (exact)",
                f"{tests['sign_test']['positive']} up, {tests['sign_test']['negative']} down",
                _p(tests["sign_test"]),
            ),
            ("GEE logistic, odds ratio second / first [95 %]", odds, _p(gee)),
            (
                "Pooled McNemar (treats trials as independent)",
                f"{pooled.get('pairs', 0)} pairs",
                _p(pooled) if pooled else "–",
            ),
        ]
        out += [
            f'<h3 data-comparison="{_e(key)}">{_e(metric)} rate: {_e(first)} vs {_e(second)}</h3>',
            _table(("Participant", _e(first), _e(second), "Difference"), rows, role=f"rates-{key}"),
            f"<p>{s['n']} participant(s); mean difference {_pct(mean['mean'], True)}"
            + (
                f" [{_pct(mean['ci_low'], True)}, {_pct(mean['ci_high'], True)}]"
                if mean["ci_low"] is not None
                else ""
            )
            + f"; median {_pct(median['median'], True)}"
            + (
                f" [{_pct(median['ci_low'], True)}, {_pct(median['ci_high'], True)}]"
                if median["ci_low"] is not None
                else ""
            )
            + (
                f"; left out (one controller only): {_e(', '.join(c['incomplete']))}"
                if c["incomplete"]
                else ""
            )
            + "</p>",
            _table(("Test", "", "p"), test_rows, role=f"tests-{key}"),
            data.figure(
                paired_figure(c), f"paired_{key}", f"{metric} rate by participant, {first} vs {second}"
            ),
        ]
    return "\n".join(out)


def quality_section(data: StudyData) -> str:
    """The rules trials were judged by, trials left out by reason and by rule, each trial's quality."""
    from app.figures.plots import exclusion_figure

    excluded = data.results["excluded"]
    recorded = data.results["rules"]["recorded"]
    out = [
        "<p>Every trial is judged by the exclusion rules recorded with it (those its live session "
        "applied; a trial that failed one was stored <code>invalid</code> and repeated in the plan).</p>"
    ]
    if recorded:
        names = list(ExclusionRules.model_fields)
        out.append(
            _table(
                ("Trials", *names),
                (
                    [
                        str(r["trials"]),
                        *(_e(r["rules"][n]) if r["rules"][n] is not None else "off" for n in names),
                    ]
                    for r in recorded
                ),
                role="rules",
            )
        )
    by_reason = Counter(item["reason"] for item in excluded["by_trial"])
    if by_reason:
        out.append(
            data.figure(
                exclusion_figure(dict(by_reason.most_common())),
                "excluded_by_reason",
                "Trials left out, by reason",
            )
        )
    by_rule = excluded["data_quality"]["by_rule"]
    out.append(
        '<p data-role="by-rule">Trials that failed each rule (invalid ones included): '
        + (_e(", ".join(f"{r} {n}" for r, n in by_rule.items())) or "none")
        + "</p>"
    )
    shares = [name for name, _ in SHARE_RULES.values()]
    quality = data.results["quality"]
    summary = []
    for name in shares:
        values = [q[f"{name}_share"] for q in quality if q[f"{name}_share"] is not None]
        mean = sum(values) / len(values) if values else None
        summary.append((_e(name), str(len(values)), _pct(mean), _pct(max(values)) if values else "–"))
    out.append("<p>Share of each trial's ticks, over the trials that recorded it:</p>")
    out.append(_table(("Ticks", "Trials", "Mean share", "Largest share"), summary, role="quality-summary"))
    rows = []
    for q in data.results["quality"]:
        rows.append(
            (
                f'<span data-trial="{q["trial_id"]}">{q["trial_id"]}</span>',
                _e(q["participant_id"]),
                _e(q["plan_index"]),
                _e(q["controller"]),
                "yes" if q["practice"] else "",
                _e(q["status"]),
                _e(q["ticks"]),
                *(_pct(q[f"{n}_share"]) if q[f"{n}_share"] is not None else "–" for n in shares),
                _e(q["connections"]),
                _e(", ".join(q["failed"])),
                f'<span data-trial-excluded="{q["trial_id"]}">{_e(q["excluded_by"] or "")}</span>',
            )
        )
    out.append(f"<details open><summary>Every trial ({len(rows)})</summary>")
    out.append(
        _table(
            (
                "Trial",
                "Participant",
                "Plan index",
                "Controller",
                "Practice",
                "Status",
                "Ticks",
                *(f"{n} [%]" for n in shares),
                "Connections",
                "Rules failed",
                "Left out by",
            ),
            rows,
            role="quality",
        )
    )
    out.append("</details>")
    return "\n".join(out)


def settings_section(data: StudyData) -> str:
    """The code versions that ran the trials, the algorithm settings (and which ones varied), and
    the version that wrote this report."""
    versions = Counter(t["code_version"] for t in data.trials)
    out = [
        _table(
            ("Code version", "Trials"),
            ((f"<code>{_e(v)}</code>", str(n)) for v, n in versions.most_common()),
            role="versions",
        ),
        f"<p>Report written by <code>{_e(current_code_version())}</code>.</p>",
    ]
    common = _common_settings(data.trials)
    if common:
        varied = _varied_settings(data.trials)
        rows = [
            (
                f"<code>{_e(section)}.{_e(name)}</code>",
                f"<code>{_e(json.dumps(value))}</code>",
                "varied" if f"{section}.{name}" in varied else "",
            )
            for section, fields in common.items()
            for name, value in fields.items()
        ]
        out.append(f"<p>Algorithm settings of most trials ({len(rows)} fields):</p>")
        out.append(_table(("Setting", "Value", ""), rows, role="settings"))
    return "\n".join(out)


Section = tuple[str, str, Callable[[StudyData], str]]
"""A report section: its anchor id, its title, and the function that writes its HTML."""


def questionnaire_section(data: StudyData) -> str:
    """Each questionnaire item's (and score's) mean per controller over the participants' own
    means, with its 95 % t interval, and the exact Wilcoxon test of the participants' differences
    (``app.questionnaires.results``)."""
    from app.questionnaires.results import questionnaire_results_of_db

    answers = questionnaire_results_of_db(data.db)
    if not answers["questionnaires"]:
        return '<p class="muted">No questionnaire answers in this database.</p>'
    left_out = answers["excluded"]
    parts = [
        f"<p>Answers left out: {left_out['practice']} about practice trials, {left_out['withdrawn']} of "
        f"withdrawn participants, {left_out['skipped']} skipped optional items. Each participant's "
        "mean under a controller first, then the mean over participants.</p>"
    ]

    def number(value: float | None) -> str:
        return "–" if value is None else f"{value:.2f}"

    for q in answers["questionnaires"]:
        parts.append(
            f'<h3>{_e(q["title"])} <span class="muted">({_e(q["questionnaire_id"])}, asked '
            f"{_e(q['when'].replace('_', ' '))}, {q['participants']} participants, sha256 "
            f"{_e(q['sha256'][:12])}…)</span></h3>"
        )
        numeric = [item for item in q["items"] if "per_controller" in item]
        if not numeric:
            continue
        rows = []
        for item in numeric:
            cells = [
                f"{number(c['mean'])} [{number(c['ci_low'])}, {number(c['ci_high'])}] (n {c['n']})"
                for c in item["per_controller"]
            ]
            tests = "; ".join(
                f"{_e(t['second'])} − {_e(t['first'])}: p {_p(t)}" for t in item.get("tests", [])
            )
            rows.append([_e(item["text"]) + (" (score)" if item["score"] else ""), *cells, tests or "–"])
        head = ["item", *[str(c["controller"] or "all") for c in numeric[0]["per_controller"]]]
        parts.append(
            _table([*head, "Wilcoxon (participants' differences)"], rows, role=q["questionnaire_id"])
        )
    return "\n".join(parts)


def protocol_section(data: StudyData) -> str:
    """The frozen protocol versions (``app.study.versions``): the pre-registration the analysis is
    held to, each with its SHA-256, when it was frozen, its participants and its canonical text."""
    from app.study.versions import frozen_protocols

    versions = frozen_protocols(data.db)
    if not versions:
        return '<p class="muted">No protocol file: the plans came from the dashboard\'s participant form.</p>'
    parts = []
    for v in versions:
        content = json.loads(v["text"])
        primary = (
            f"{content.get('primary_outcome')} rate, {' vs '.join(content.get('primary_comparison') or [])}, "
            f"by {content.get('analysis', '–')} at alpha {content.get('alpha', '–')}"
        )
        parts.append(
            f"<h3>Version {v['version']}: {_e(v['name'])}</h3><p>SHA-256 <code>{_e(v['sha256'])}</code>, "
            f"frozen {_e(v['frozen_at'])} (source {_e(v['source'])}); {len(v['participants'])} "
            f"participant(s): {_e(', '.join(v['participants']) or 'none')}. Primary outcome: "
            f"{_e(primary)}.</p><details><summary>The frozen text</summary><pre>{_e(v['text'])}</pre></details>"
        )
    return "\n".join(parts)


def measures_section(data: StudyData) -> str:
    """How the participants raced (``app.race.human_measures``), by controller with the
    participants' paired Wilcoxon tests."""
    from app.race.human_measures import study_measures

    def positions(ids: list[int]) -> dict[int, list[dict[str, Any]]]:
        from app.storage.store import read_tick_positions

        conn = open_readonly(data.db)
        try:
            return read_tick_positions(conn, ids)
        finally:
            conn.close()

    out_ids = [item["trial_id"] for item in data.results["excluded"]["by_trial"]]
    summary = study_measures(data.trials, out_ids, positions)
    if not summary["trials"]:
        return '<p class="muted">No counted human trial with ticks.</p>'

    def number(value: float | None) -> str:
        return "–" if value is None else f"{value:.2f}"

    rows = []
    for name, m in summary["measures"].items():
        cells = [
            f"{number(c['mean'])} [{number(c['ci_low'])}, {number(c['ci_high'])}] (n {c['n']})"
            for c in m["per_controller"]
        ]
        tests = "; ".join(f"{_e(t['second'])} − {_e(t['first'])}: p {_p(t)}" for t in m["tests"]) or "–"
        rows.append([_e(name), *cells, tests])
    head = ["measure", *[str(c) for c in summary["controllers"]], "Wilcoxon (participants' differences)"]
    return (
        f"<p>{summary['trials']} counted human trials; each participant's mean under a controller first "
        "(closest gap: ego x minus opponent x [m]; alongside: |gap| under one robot length).</p>"
        + _table(head, rows, role="human-measures")
    )


SECTIONS: tuple[Section, ...] = (
    ("design", "Design", design_section),
    ("protocol", "Protocol (frozen)", protocol_section),
    ("participants", "Participants", participants_section),
    ("analysis", "Analysis by participant", analysis_section),
    ("measures", "How the participants raced", measures_section),
    ("questionnaires", "Questionnaires", questionnaire_section),
    ("quality", "Data quality", quality_section),
    ("settings", "Settings and code version", settings_section),
)
"""The report's sections, in order."""


# ------------------------------------------------------------------------------ helpers
def _counted(data: StudyData) -> list[Mapping[str, Any]]:
    out_ids = {item["trial_id"] for item in data.results["excluded"]["by_trial"]}
    return [t for t in data.trials if t["id"] not in out_ids]


def _exclusion_line(excluded: Mapping[str, Any]) -> str:
    from app.race.human_analysis import format_exclusions

    return format_exclusions(excluded)


def _orders(plans: list[dict[str, Any]]) -> str:
    """How the plans order the controllers: alternating trial by trial or in blocks (a plan without
    a stored design alternates), with counts when the plans differ."""
    named = {
        "alternating": "measured trials alternate the controllers",
        "blocked": "the controllers in blocks",
    }
    orders = Counter(
        json.loads(p["design"]).get("order", "alternating") if p.get("design") else "alternating"
        for p in plans
    )
    if len(orders) == 1:
        return named.get(next(iter(orders)), next(iter(orders)))
    return "; ".join(f"{named.get(o, o)} ({n} participants)" for o, n in sorted(orders.items()))


def _common_settings(trials: list[dict[str, Any]]) -> dict[str, Any] | None:
    texts = Counter(json.dumps(t["settings"], sort_keys=True) for t in trials if t.get("settings"))
    return json.loads(texts.most_common(1)[0][0]) if texts else None


def _varied_settings(trials: list[dict[str, Any]]) -> set[str]:
    values: dict[str, set[str]] = defaultdict(set)
    for t in trials:
        for section, fields in (t.get("settings") or {}).items():
            for name, value in (fields or {}).items() if isinstance(fields, dict) else ():
                values[f"{section}.{name}"].add(json.dumps(value, sort_keys=True))
    return {k for k, v in values.items() if len(v) > 1}


STYLE = """
body{font:14px/1.45 system-ui,sans-serif;margin:2em auto;max-width:1100px;padding:0 1em;color:#222}
h1{font-size:1.6em}h2{border-bottom:1px solid #ccc;padding-bottom:.2em;margin-top:2em}
table{border-collapse:collapse;margin:.6em 0;font-size:13px}
th,td{border:1px solid #ddd;padding:.25em .55em;text-align:left;vertical-align:top}
th{background:#f3f3f3}tbody tr:nth-child(even){background:#fafafa}
figure{margin:1em 0}img{max-width:100%;height:auto}figcaption{color:#666;font-size:12px}
nav a{margin-right:1em}code{font-size:12px}.muted{color:#666}
table[data-role=quality] td{white-space:nowrap}summary{cursor:pointer;margin:.5em 0}
"""


def write_report(db: Path, out: Path) -> Path:
    """Write ``out/report.html`` and its figures (``out/figures``); the report's path.

    ReportError for a database that is not RaceLab's or an output folder that cannot be written."""
    db, out = Path(db), Path(out)
    people, trials = read_study(db)
    figures = out / FIGURES_DIR
    try:
        figures.mkdir(parents=True, exist_ok=True)
        probe = out / f".{REPORT_FILE}.writing"
        probe.write_text("", encoding="utf-8")
        probe.unlink()
    except OSError as error:
        raise ReportError(f"cannot write the report into {out}: {error.strerror or error}") from None
    data = StudyData(db, people, trials, results(trials, participants=people), figures)
    body = []
    for anchor, title, build in SECTIONS:
        body.append(f'<section id="{anchor}"><h2>{_e(title)}</h2>\n{build(data)}\n</section>')
    nav = " ".join(f'<a href="#{a}">{_e(t)}</a>' for a, t, _ in SECTIONS)
    page = (
        '<!doctype html>\n<html lang="en"><head><meta charset="utf-8">'
        f"<title>RaceLab study report: {_e(db.name)}</title><style>{STYLE}</style></head><body>"
        f'<h1>RaceLab study report</h1><p class="muted">Database <code>{_e(db)}</code>, written '
        f"{_e(utc_now())}.</p><nav>{nav}</nav>\n" + "\n".join(body) + "\n</body></html>\n"
    )
    path = out / REPORT_FILE
    path.write_text(page, encoding="utf-8")
    return path

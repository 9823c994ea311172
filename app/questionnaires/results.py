"""Questionnaire answers by controller, with the participant as the unit.

For every numeric item (likert, slider) and score (the mean of some items, e.g. the raw TLX) of
each questionnaire definition (by its SHA-256: a changed file is reported on its own):

- each participant's mean under each controller (over the trials or blocks asked about), then
  the mean of those across participants with its 95 % t interval (``human_analysis.mean_interval``);
- for each pair of controllers, the exact Wilcoxon signed-rank test on the participants'
  differences second - first (``human_analysis.wilcoxon_test``, the same test as the rates).

A score counts for an occasion only when every item it averages has a value there. Choice items
get counts per option and controller; text items only their number of answers. Answers about
practice, skipped items and participants who withdrew are left out. ``end`` questionnaires have
no controller: their items are summarised over all participants (``controller`` None).
"""

from __future__ import annotations

import sqlite3
from collections import defaultdict
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

from app.race.human_analysis import summarise
from app.race.results import WITHDRAWN, controllers_of


def _numeric_values(
    answers: list[Mapping[str, Any]], definition: Mapping[str, Any]
) -> dict[str, list[tuple[str, str | None, float]]]:
    """{item or score id: [(participant, controller, value), ...]} of one definition's answers."""
    by_occasion: dict[tuple[str, int], dict[str, float]] = defaultdict(dict)
    controller_of: dict[tuple[str, int], str | None] = {}
    out: dict[str, list[tuple[str, str | None, float]]] = defaultdict(list)
    for a in answers:
        if a["value_number"] is None:
            continue
        key = (a["participant_id"], a["after_index"])
        by_occasion[key][a["item_id"]] = float(a["value_number"])
        controller_of[key] = a["controller"]
        out[a["item_id"]].append((a["participant_id"], a["controller"], float(a["value_number"])))
    for score in definition.get("scores", []):
        for key, values in by_occasion.items():
            if all(i in values for i in score["mean_of"]):
                mean = sum(values[i] for i in score["mean_of"]) / len(score["mean_of"])
                out[score["id"]].append((key[0], controller_of[key], mean))
    return out


def questionnaire_results(
    answers: Iterable[Mapping[str, Any]],
    definitions: Iterable[Mapping[str, Any]],
    participants: Iterable[Mapping[str, Any]] = (),
) -> dict[str, Any]:
    """Every questionnaire's items by controller (module docstring).

    answers: ``answers`` rows; definitions: ``questionnaires`` rows (sha256, definition parsed);
    participants: rows with id and status (withdrawn ones are left out). Returns
    {"controllers", "excluded": {practice, withdrawn, skipped}, "questionnaires": [{questionnaire_id,
    sha256, title, when, participants, items: [{id, text, kind, score, per_controller, tests,
    participants} | {id, text, kind, counts}]}]}.
    """
    gone = {p["id"] for p in participants if p.get("status") == WITHDRAWN}
    rows = list(answers)
    excluded = {
        "practice": sum(1 for a in rows if a["practice"] and a["participant_id"] not in gone),
        "withdrawn": sum(1 for a in rows if a["participant_id"] in gone),
        "skipped": sum(
            1
            for a in rows
            if not a["practice"]
            and a["participant_id"] not in gone
            and a["value_number"] is None
            and a["value_text"] is None
        ),
    }
    kept = [a for a in rows if not a["practice"] and a["participant_id"] not in gone]
    controllers: list[str | None] = list(controllers_of([a for a in kept if a["controller"] is not None]))
    out = []
    for d in definitions:
        definition = d["definition"]
        mine = [a for a in kept if a["questionnaire_sha256"] == d["sha256"]]
        if not mine:
            continue
        shown: list[str | None] = [None] if definition["when"] == "end" else controllers
        numeric = _numeric_values(mine, definition)
        items = []
        for item in definition["items"]:
            entry = {"id": item["id"], "text": item["text"], "kind": item["kind"], "score": False}
            if item["kind"] in ("likert", "slider"):
                low, high = (1, item["points"]) if item["kind"] == "likert" else (0, 100)
                entry |= {"scale": [low, high], "anchors": item["anchors"]}
                entry |= summarise(
                    numeric.get(item["id"], []), shown, f"{d['questionnaire_id']}.{item['id']}"
                )
            elif item["kind"] == "choice":
                counts = {str(c): dict.fromkeys(item["options"], 0) for c in shown}
                for a in mine:
                    if a["item_id"] == item["id"] and a["value_text"] is not None:
                        counts[str(a["controller"])][a["value_text"]] += 1
                entry["counts"] = counts
            else:
                entry["answers"] = sum(1 for a in mine if a["item_id"] == item["id"] and a["value_text"])
            items.append(entry)
        for score in definition.get("scores", []):
            entry = {"id": score["id"], "text": score["label"], "kind": "score", "score": True}
            entry |= summarise(numeric.get(score["id"], []), shown, f"{d['questionnaire_id']}.{score['id']}")
            items.append(entry)
        out.append(
            {
                "questionnaire_id": d["questionnaire_id"],
                "sha256": d["sha256"],
                "title": definition["title"],
                "when": definition["when"],
                "participants": len({a["participant_id"] for a in mine}),
                "items": items,
            }
        )
    return {
        "controllers": [c for c in controllers if c is not None],
        "excluded": excluded,
        "questionnaires": out,
    }


def questionnaire_results_of_db(db: Path) -> dict[str, Any]:
    """``questionnaire_results`` of a RaceLab database, read through a read-only connection (a
    running server may keep writing); a database from before questionnaires gives none."""
    from app.storage.readonly import open_readonly

    conn = open_readonly(Path(db))
    try:
        conn.row_factory = sqlite3.Row
        tables = {r[0] for r in conn.execute("SELECT name FROM sqlite_master WHERE type = 'table'")}
        if "answers" not in tables:
            return questionnaire_results([], [])
        import json

        answers = [dict(r) for r in conn.execute("SELECT * FROM answers ORDER BY id")]
        definitions = [
            {**dict(r), "definition": json.loads(r["definition"])}
            for r in conn.execute("SELECT * FROM questionnaires ORDER BY first_loaded_at, sha256")
        ]
        people = [dict(r) for r in conn.execute("SELECT id, status FROM participants")]
    finally:
        conn.close()
    return questionnaire_results(answers, definitions, people)

"""Which questionnaire a participant owes now, and the check of each answer before it is stored.

After the plan item at index ``i`` finished (the session's position is then i + 1) these are due,
in this order: every ``after_trial`` questionnaire, every ``after_block`` one when item i ends its
block (``app.study.plans.blocks_of``), and after the plan's last item every ``end`` one; each in
the file's order, and after practice only those marked ``practice``. A questionnaire is done
when every item has a row (a skipped optional item has one without a value), so the server, not
the page, knows where a reload resumes. The session stays in phase 'questionnaire' until all due
are done: no race starts before.
"""

from __future__ import annotations

import contextlib
import math
from dataclasses import dataclass
from datetime import datetime
from typing import Any

from app.questionnaires.spec import Loaded
from app.storage.store import Store, utc_now
from app.study.plans import blocks_of

DURATION_SLACK_S = 2.0
"""How much longer than the server saw pass an answer's page-measured time may be [s]."""


@dataclass(frozen=True)
class Occasion:
    """One questionnaire due after plan item ``after_index``: about that trial, its block, or the study."""

    loaded: Loaded
    after_index: int
    block: int | None
    controller: str | None
    practice: bool

    @property
    def questionnaire(self):
        return self.loaded.questionnaire


def occasions_after(loaded: tuple[Loaded, ...], items: list[dict], index: int) -> list[Occasion]:
    """The questionnaires asked after plan item ``index`` (module docstring), in order."""
    if not 0 <= index < len(items):
        return []
    item = items[index]
    practice = bool(item["practice"])
    out: list[Occasion] = []
    for entry in loaded:
        q = entry.questionnaire
        if q.when == "after_trial" and (q.practice or not practice):
            out.append(Occasion(entry, index, None, item["controller"], practice))
    start = 0
    for number, block in enumerate(blocks_of(items)):
        end = start + len(block) - 1
        if end == index:
            for entry in loaded:
                q = entry.questionnaire
                if q.when == "after_block" and (q.practice or not practice):
                    out.append(Occasion(entry, index, number, item["controller"], practice))
        start = end + 1
    if index == len(items) - 1:
        out += [
            Occasion(entry, index, None, None, False) for entry in loaded if entry.questionnaire.when == "end"
        ]
    return out


@dataclass(frozen=True)
class Due:
    """The questionnaire to answer now, the items already answered, and how many are due in all."""

    occasion: Occasion
    answered: frozenset[str]
    remaining: int
    """Questionnaires due now, this one included [-]."""

    def next_item(self):
        """The first item without an answer."""
        return next(i for i in self.occasion.questionnaire.items if i.id not in self.answered)


class AnswerRefused(ValueError):
    """An answer the server does not store; ``status`` is the HTTP status to answer with."""

    def __init__(self, status: int, message: str):
        super().__init__(message)
        self.status = status


class QuestionnaireGate:
    """The server's questionnaires (``--questionnaires``) against what each participant answered."""

    def __init__(self, loaded: tuple[Loaded, ...], store: Store):
        self.loaded = loaded
        self.store = store

    def due(self, participant_id: str, plan: dict, position: int) -> Due | None:
        """What the participant at ``position`` (plan items done) must answer now, or None."""
        if not self.loaded or position < 1:
            return None
        items = plan.get("trials") or []
        occasions = occasions_after(self.loaded, items, position - 1)
        if not occasions:
            return None
        answered = self.store.answered_items(participant_id, position - 1)
        open_ = [
            o
            for o in occasions
            if any((o.questionnaire.id, i.id) not in answered for i in o.questionnaire.items)
        ]
        if not open_:
            return None
        first = open_[0]
        done = frozenset(item for qid, item in answered if qid == first.questionnaire.id)
        return Due(first, done, len(open_))

    def record(self, participant_id: str, plan: dict, position: int, body: Any, wait_s: float) -> dict:
        """Check an answer (AnswerRefused with the status and the reason) and store it.

        body: questionnaire_id, questionnaire_sha256, after_index, item_id, value, duration_s [s].
        409 when it is not the questionnaire due now (or that item is answered), 422 when the item
        or the value is wrong or the time is more than the server saw pass.
        """
        due = self.due(participant_id, plan, position)
        if due is None:
            raise AnswerRefused(409, "no questionnaire is due now")
        occasion = due.occasion
        q = occasion.questionnaire
        if body.questionnaire_id != q.id or body.after_index != occasion.after_index:
            raise AnswerRefused(
                409,
                f"the questionnaire due now is {q.id!r} after trial {occasion.after_index + 1}, "
                f"not {body.questionnaire_id!r} after trial {body.after_index + 1}: reload the page",
            )
        if body.questionnaire_sha256 != occasion.loaded.sha256:
            raise AnswerRefused(
                409, f"questionnaire {q.id!r} has changed since the page showed it: reload the page"
            )
        item = q.item(body.item_id)
        if item is None:
            raise AnswerRefused(422, f"questionnaire {q.id!r} has no item {body.item_id!r}")
        if item.id in due.answered:
            raise AnswerRefused(409, f"item {item.id!r} is already answered")
        from app.questionnaires.spec import check_answer

        try:
            number, text = check_answer(item, body.value)
        except ValueError as error:
            raise AnswerRefused(422, str(error)) from None
        self._check_duration(participant_id, occasion.after_index, body.duration_s, wait_s)
        return self.store.add_answer(
            {
                "participant_id": participant_id,
                "questionnaire_id": q.id,
                "questionnaire_sha256": occasion.loaded.sha256,
                "occasion": q.when,
                "after_index": occasion.after_index,
                "block": occasion.block,
                "controller": occasion.controller,
                "practice": occasion.practice,
                "item_id": item.id,
                "kind": item.kind,
                "value_number": number,
                "value_text": text,
                "duration_s": body.duration_s,
            },
            wait_s=wait_s,
        )

    def _check_duration(
        self, participant_id: str, after_index: int, duration_s: float, wait_s: float
    ) -> None:
        """422 when the page says the item took longer than the server saw pass since the
        questionnaires after ``after_index`` could be shown (that trial's end, or the last answer).

        The session shows a questionnaire once the race ended, while the trial's result may still
        be queued for the writer: the answer waits for it (at most ``wait_s`` [s]), and is refused
        (409) while it is not stored, so that no answer is stored without the trial it is about."""
        if not math.isfinite(duration_s) or duration_s < 0:
            raise AnswerRefused(422, f"duration_s must be a time >= 0 [s], got {duration_s!r}")
        opened = self.store.questionnaire_opened_at(participant_id, after_index)
        if opened is None:
            with contextlib.suppress(TimeoutError):
                self.store.flush(timeout=wait_s)
            opened = self.store.questionnaire_opened_at(participant_id, after_index)
        if opened is None:
            raise AnswerRefused(
                409, f"trial {after_index + 1} is still being stored: send the answer again in a moment"
            )
        elapsed = (datetime.fromisoformat(utc_now()) - datetime.fromisoformat(opened)).total_seconds()
        if duration_s > elapsed + DURATION_SLACK_S:
            raise AnswerRefused(
                422,
                f"duration_s {duration_s:.1f} s is longer than the {elapsed:.1f} s since the questionnaire "
                "could be shown",
            )


def page_view(due: Due) -> dict[str, Any]:
    """What the page shows of a due questionnaire: its text and items (never the controller)."""
    occasion = due.occasion
    q = occasion.questionnaire
    return {
        "questionnaire_id": q.id,
        "questionnaire_sha256": occasion.loaded.sha256,
        "after_index": occasion.after_index,
        "when": q.when,
        "practice": occasion.practice,
        "title": q.title,
        "intro": q.intro,
        "items": [item.model_dump(mode="json") for item in q.items],
        "answered": sorted(due.answered),
        "next_item": due.next_item().id,
        "remaining": due.remaining,
    }

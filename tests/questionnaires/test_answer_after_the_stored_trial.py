"""An answer about a trial waits for that trial's result to be stored: the session shows the
questionnaire when the race ends, while the result may still be queued behind another writer."""

from __future__ import annotations

import json
import sqlite3
from types import SimpleNamespace

import pytest

from app.live.questionnaires import AnswerRefused, QuestionnaireGate
from app.questionnaires.spec import load_questionnaires
from app.storage.store import Store


def _plan() -> dict:
    return {
        "trials": [
            {"index": i, "controller": c, "practice": False, "block": i, "seed": i}
            for i, c in enumerate(("mixed", "conventional"))
        ]
    }


def test_an_answer_waits_for_its_trial_and_is_refused_while_it_is_not_stored(tmp_path):
    path = tmp_path / "q.json"
    item = {"id": "a", "kind": "text", "text": "x"}
    path.write_text(
        json.dumps({"questionnaires": [{"id": "t", "title": "T", "when": "after_trial", "items": [item]}]})
    )
    loaded = load_questionnaires(path)
    with Store(tmp_path / "a.db") as store:
        store.create_participant("p1", plan=_plan())
        entry = loaded[0]
        store.register_questionnaires(
            [
                {
                    "sha256": entry.sha256,
                    "questionnaire_id": "t",
                    "definition": entry.questionnaire.definition(),
                    "source": "q.json",
                }
            ]
        )
        trial = store.start_trial(
            participant_id="p1",
            plan_index=0,
            practice=False,
            controller="mixed",
            opponent_kind="human",
            seed=0,
            settings={},
            code_version="test",
            input_source="browser",
        )
        gate = QuestionnaireGate(loaded, store)
        due = gate.due("p1", _plan(), 1)
        assert due is not None  # due by the plan position alone

        def body(duration_s: float) -> SimpleNamespace:
            return SimpleNamespace(
                questionnaire_id="t",
                questionnaire_sha256=due.occasion.loaded.sha256,
                after_index=0,
                item_id="a",
                value="fine",
                duration_s=duration_s,
            )

        other = sqlite3.connect(tmp_path / "a.db", isolation_level=None)
        other.execute("BEGIN IMMEDIATE")  # another writer holds the lock: the result stays queued
        finished = store.finish_trial(
            trial, outcome="blocked", time_s=60.0, final_gap=1.0, lateness=None, input_health=None, mpc=None
        )
        with pytest.raises(AnswerRefused, match="trial 1 is still being stored") as refused:
            gate.record("p1", _plan(), 1, body(1.0), 0.5)
        assert refused.value.status == 409
        other.execute("ROLLBACK")
        other.close()
        finished.result(timeout=30)
        with pytest.raises(AnswerRefused, match="longer than"):  # checked against the stored end
            gate.record("p1", _plan(), 1, body(3600.0), 5.0)
        stored = gate.record("p1", _plan(), 1, body(0.0), 5.0)
        assert stored["trial_id"] == trial and stored["value_text"] == "fine"
        assert [a["trial_id"] for a in store.list_answers("p1")] == [trial]

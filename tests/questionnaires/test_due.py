"""When each questionnaire is due (blocks, practice, the end) and what the store keeps of an answer."""

from __future__ import annotations

import json

import pytest

from app.live.questionnaires import occasions_after
from app.questionnaires.spec import load_questionnaires
from app.storage.store import AlreadyAnswered, Store
from app.study.plans import blocks_of


def item(index: int, controller: str, practice: bool = False, **extra) -> dict:
    return {"index": index, "controller": controller, "seed": index, "practice": practice, **extra}


def test_a_block_is_a_run_of_the_same_block_number_or_else_of_controller_and_practice():
    old = [
        item(0, "mixed", True),
        item(1, "mixed"),
        item(2, "mixed"),
        item(3, "conventional"),
        item(4, "mixed"),
    ]
    assert [[i["index"] for i in b] for b in blocks_of(old)] == [[0], [1, 2], [3], [4]]
    numbered = [
        item(i, c, block=b)
        for i, (c, b) in enumerate([("mixed", 0), ("mixed", 0), ("mixed", 1), ("safe", 1)])
    ]
    assert [[i["index"] for i in b] for b in blocks_of(numbered)] == [[0, 1], [2, 3]]
    assert blocks_of([]) == []


@pytest.fixture
def loaded(tmp_path):
    path = tmp_path / "q.json"
    questionnaires = [
        {
            "id": "trial",
            "title": "T",
            "when": "after_trial",
            "items": [{"id": "a", "kind": "text", "text": "x"}],
        },
        {
            "id": "block",
            "title": "B",
            "when": "after_block",
            "items": [{"id": "a", "kind": "text", "text": "x"}],
        },
        {
            "id": "warmup",
            "title": "W",
            "when": "after_block",
            "practice": True,
            "items": [{"id": "a", "kind": "text", "text": "x"}],
        },
        {"id": "end", "title": "E", "when": "end", "items": [{"id": "a", "kind": "text", "text": "x"}]},
    ]
    path.write_text(json.dumps({"questionnaires": questionnaires}))
    return load_questionnaires(path)


def test_after_each_trial_after_each_block_and_at_the_end_in_that_order(loaded):
    plan = [
        item(0, "mixed", True),
        item(1, "mixed", True),
        item(2, "conventional"),
        item(3, "conventional"),
        item(4, "mixed"),
    ]
    due = {
        i: [(o.questionnaire.id, o.block, o.controller, o.practice) for o in occasions_after(loaded, plan, i)]
        for i in range(5)
    }
    assert due == {
        0: [],  # practice, mid-block: only a questionnaire marked practice, and it is per block
        1: [("warmup", 0, "mixed", True)],
        2: [("trial", None, "conventional", False)],
        3: [
            ("trial", None, "conventional", False),
            ("block", 1, "conventional", False),
            ("warmup", 1, "conventional", False),
        ],
        4: [
            ("trial", None, "mixed", False),
            ("block", 2, "mixed", False),
            ("warmup", 2, "mixed", False),
            ("end", None, None, False),
        ],
    }
    assert occasions_after(loaded, plan, 5) == [] and occasions_after((), plan, 4) == []


def test_the_store_keeps_one_answer_per_item_and_occasion_and_deletes_it_with_its_participant(
    tmp_path, loaded
):
    entry = loaded[0]
    plan = {"trials": [item(0, "mixed"), item(1, "conventional")]}
    with Store(tmp_path / "a.db") as store:
        store.create_participant("p1", plan=plan)
        definition = {
            "sha256": entry.sha256,
            "questionnaire_id": "trial",
            "definition": entry.questionnaire.definition(),
            "source": "q.json",
        }
        store.register_questionnaires([definition])
        store.register_questionnaires([{**definition, "source": "elsewhere"}])  # the first row stays
        assert [(d["sha256"], d["source"]) for d in store.list_questionnaires()] == [(entry.sha256, "q.json")]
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
        answer = {
            "participant_id": "p1",
            "questionnaire_id": "trial",
            "questionnaire_sha256": entry.sha256,
            "occasion": "after_trial",
            "after_index": 0,
            "block": None,
            "controller": "mixed",
            "practice": False,
            "item_id": "a",
            "kind": "text",
            "value_number": None,
            "value_text": "ok",
            "duration_s": 2.0,
        }
        store.abort_trial(trial, "test").result()  # not finished: no trial to name
        row = store.add_answer(answer)
        assert row["trial_id"] is None
        with pytest.raises(AlreadyAnswered):
            store.add_answer(answer)
        assert store.answered_items("p1", 0) == {("trial", "a")} and store.answered_items("p1", 1) == set()
        assert len(store.list_answers("p1")) == 1
        assert store.delete_participant("p1").result() is True
        assert store.list_answers() == []

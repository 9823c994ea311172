"""The questionnaire file: the templates load, each kind of mistake is one error naming the file,
the questionnaire and item and the problem, and ``racelab serve`` exits 2 with that one line."""

from __future__ import annotations

import json
import re
import subprocess
import sys
from pathlib import Path

import pytest

from app.questionnaires.spec import QuestionnaireError, check_answer, load_questionnaires
from tests.support.live import free_port

ROOT = Path(__file__).resolve().parents[2]


def one(item: dict, **questionnaire) -> dict:
    return {
        "questionnaires": [{"id": "q", "title": "T", "when": "after_trial", "items": [item], **questionnaire}]
    }


LIKERT = {"id": "a", "kind": "likert", "text": "Fun?", "points": 5, "anchors": ["No", "Yes"]}
SLIDER = {"id": "s", "kind": "slider", "text": "Effort?", "anchors": ["Low", "High"]}

MISTAKES = [
    (
        one({**LIKERT, "anchors": ["a", "b", "c"]}),
        "questionnaire 'q', item 'a': anchors: give 2 labels (the ends) or 5",
    ),
    (
        one({**LIKERT, "points": 1}),
        "questionnaire 'q', item 'a', field 'points': Input should be greater than or equal to 2",
    ),
    (
        one({**LIKERT, "points": 5.5}),
        "questionnaire 'q', item 'a', field 'points': Input should be a valid integer",
    ),
    (
        one({**LIKERT, "kind": "dial"}),
        "questionnaire 'q', item 'a': kind must be one of likert, slider, choice, text",
    ),
    (one({"id": "a", "text": "x"}), "questionnaire 'q', item 'a': needs a kind"),
    (one({**LIKERT, "point": 5}), "questionnaire 'q', item 'a', field 'point': is not a known field"),
    (
        one({"id": "n", "kind": "slider", "text": "x"}),
        "questionnaire 'q', item 'n', field 'anchors': is missing",
    ),
    (one({**LIKERT, "colour": "red"}), "questionnaire 'q', item 'a', field 'colour': is not a known field"),
    (
        one({**LIKERT, "id": "Bad id"}),
        "questionnaire 'q', item 'Bad id', field 'id': String should match pattern",
    ),
    (
        one({**SLIDER, "step": 7}),
        "questionnaire 'q', item 's': step: 7 does not divide the slider's 0-100 range",
    ),
    (
        one({**SLIDER, "anchors": ["Low"]}),
        "questionnaire 'q', item 's', field 'anchors': List should have at least 2 items",
    ),
    (
        one({"id": "c", "kind": "choice", "text": "x", "options": ["A", "A"]}),
        "item 'c': options: every option must be different",
    ),
    (
        one({"id": "t", "kind": "text", "text": "x", "max_length": 0}),
        "item 't', field 'max_length': Input should be greater than or equal to 1",
    ),
    (
        one(LIKERT, when="sometimes"),
        "questionnaire 'q', field 'when': Input should be 'after_trial', 'after_block' or 'end'",
    ),
    (one(LIKERT, title=""), "questionnaire 'q', field 'title': String should have at least 1 character"),
    (
        {"questionnaires": [{"id": "q", "title": "T", "when": "end", "items": []}]},
        "field 'items': List should have at least 1 item",
    ),
    (
        {"questionnaires": [{"id": "q", "title": "T", "when": "end", "items": [LIKERT, LIKERT]}]},
        "questionnaire 'q': items: the item id 'a' is used twice",
    ),
    (
        one(LIKERT, scores=[{"id": "m", "label": "M", "mean_of": ["a", "zz"]}]),
        "scores: 'm' averages 'zz', which is not a likert or slider item here",
    ),
    ({"questionnaire": []}, "field 'questionnaire': is not a known field"),
    ({}, "field 'questionnaires': is missing"),
    ([1, 2], "the file must hold a mapping with a 'questionnaires' list"),
]


@pytest.mark.parametrize(("content", "problem"), MISTAKES)
def test_each_mistake_is_one_error_naming_the_file_the_place_and_the_problem(tmp_path, content, problem):
    path = tmp_path / "q.json"
    path.write_text(json.dumps(content))
    with pytest.raises(QuestionnaireError) as caught:
        load_questionnaires(path)
    message = str(caught.value)
    assert message.startswith(f"questionnaire file {path}: ") and problem in message, message
    assert "\n" not in message


@pytest.mark.parametrize(
    ("name", "text", "problem"),
    [
        ("q.yaml", "questionnaires: [\n", "malformed YAML at line 2"),
        ("q.json", '{"questionnaires": [', "malformed JSON at line 1"),
        ("q.json", '{"questionnaires": NaN}', "NaN is not a number a questionnaire takes"),
        ("q.txt", "questionnaires: []", "use a YAML (.yaml) or JSON (.json) file, not '.txt'"),
        ("q.yaml", "", "the file must hold a mapping"),
    ],
)
def test_a_malformed_file_is_one_error(tmp_path, name, text, problem):
    path = tmp_path / name
    path.write_text(text)
    with pytest.raises(QuestionnaireError, match=re.escape(problem)):
        load_questionnaires(path)


def test_an_unknown_name_and_a_questionnaire_twice_are_refused(tmp_path):
    with pytest.raises(
        QuestionnaireError, match="no such file, and not a shipped template \\(nasa-tlx, robot\\)"
    ):
        load_questionnaires("nasa-tlx,robots")
    with pytest.raises(QuestionnaireError, match="questionnaire 'nasa_tlx' is also in"):
        load_questionnaires("nasa-tlx,nasa-tlx")


def test_the_templates_are_raw_nasa_tlx_and_the_robot_items():
    tlx, robot = load_questionnaires("nasa-tlx,robot")
    tlx, robot = tlx.questionnaire, robot.questionnaire
    assert [i.id for i in tlx.items] == [
        "mental",
        "physical",
        "temporal",
        "performance",
        "effort",
        "frustration",
    ]
    assert all(i.kind == "slider" and i.step == 5 for i in tlx.items)
    assert tlx.item("performance").anchors == ["Perfect", "Failure"]
    assert [s.mean_of for s in tlx.scores] == [[i.id for i in tlx.items]]
    assert [i.id for i in robot.items] == ["aggressive", "predictable", "fair", "hard_to_pass"]
    assert all(i.kind == "likert" and i.points == 7 for i in robot.items)
    assert load_questionnaires(None) == () and load_questionnaires("") == ()


def test_the_hash_follows_what_is_asked_not_the_layout(tmp_path):
    a, b, c = tmp_path / "a.yaml", tmp_path / "b.json", tmp_path / "c.json"
    a.write_text(
        "# comment\nquestionnaires:\n  - {id: q, title: T, when: end, items: [{id: a, kind: text, text: x}]}\n"
    )
    content = one({"id": "a", "kind": "text", "text": "x"}, when="end")
    b.write_text(json.dumps(content, indent=4))
    content["questionnaires"][0]["items"][0]["text"] = "y"
    c.write_text(json.dumps(content))
    (qa,), (qb,), (qc,) = (load_questionnaires(p) for p in (a, b, c))
    assert qa.sha256 == qb.sha256 != qc.sha256


@pytest.mark.parametrize(
    ("item", "value", "stored"),
    [
        (LIKERT, 3, (3.0, None)),
        ({**SLIDER, "step": 5}, 35, (35.0, None)),
        ({**SLIDER, "step": 5}, 35.0, (35.0, None)),
        ({"id": "c", "kind": "choice", "text": "x", "options": ["A", "B"]}, "B", (None, "B")),
        ({"id": "t", "kind": "text", "text": "x", "required": False}, "  ", (None, None)),
        ({**LIKERT, "required": False}, None, (None, None)),
    ],
)
def test_an_answer_is_stored_as_its_number_or_text(tmp_path, item, value, stored):
    path = tmp_path / "q.json"
    path.write_text(json.dumps(one(item)))
    ((loaded),) = load_questionnaires(path)
    assert check_answer(loaded.questionnaire.items[0], value) == stored


@pytest.mark.parametrize(
    ("item", "value", "problem"),
    [
        (LIKERT, True, "whole number from 1 to 5"),
        (LIKERT, 0, "whole number from 1 to 5"),
        (SLIDER, float("nan"), "number from 0 to 100"),
        (SLIDER, float("inf"), "number from 0 to 100"),
        (SLIDER, -1, "number from 0 to 100"),
        (SLIDER, "50", "number from 0 to 100"),
        ({**SLIDER, "step": 5}, 52.5, "steps of 5"),
        ({"id": "t", "kind": "text", "text": "x", "max_length": 3}, "four", "at most 3 characters, got 4"),
        ({"id": "t", "kind": "text", "text": "x"}, 4, "takes text"),
        (LIKERT, None, "needs an answer"),
    ],
)
def test_a_wrong_answer_is_refused_with_its_reason(tmp_path, item, value, problem):
    path = tmp_path / "q.json"
    path.write_text(json.dumps(one(item)))
    ((loaded),) = load_questionnaires(path)
    with pytest.raises(ValueError, match=problem):
        check_answer(loaded.questionnaire.items[0], value)


def test_serve_with_a_bad_questionnaire_file_exits_2_with_one_line(tmp_path):
    path = tmp_path / "q.yaml"
    path.write_text(
        "questionnaires:\n  - {id: q, title: T, when: later, items: [{id: a, kind: text, text: x}]}\n"
    )
    done = subprocess.run(
        [sys.executable, "-m", "app.cli", "serve", "--no-viser", "--port", str(free_port())]
        + ["--db", str(tmp_path / "r.db"), "--questionnaires", str(path)],
        capture_output=True,
        text=True,
        cwd=ROOT,
        timeout=120,
    )
    assert done.returncode == 2
    assert f"questionnaire file {path}: questionnaire 'q', field 'when': Input should be" in done.stderr
    assert "Traceback" not in done.stderr and len(done.stderr.strip().splitlines()) == 1, done.stderr
    assert not (tmp_path / "r.db").exists()

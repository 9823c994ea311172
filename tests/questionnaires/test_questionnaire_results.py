"""Questionnaire results against numbers worked out by hand: participant means first, then across
participants, the exact Wilcoxon test on the differences, and the raw TLX score."""

from __future__ import annotations

import math
import statistics

import pytest
from scipy import stats

from app.questionnaires.results import questionnaire_results, questionnaire_results_of_db
from app.questionnaires.spec import load_questionnaires
from app.storage.store import Store
from app.study.plans import make_plan

ROBOT, TLX = load_questionnaires("robot,nasa-tlx")


def definition_row(loaded) -> dict:
    q = loaded.questionnaire
    return {"sha256": loaded.sha256, "questionnaire_id": q.id, "definition": q.definition()}


def answer(pid, controller, after_index, item, value, *, loaded=ROBOT, practice=False, text=None) -> dict:
    return {
        "participant_id": pid,
        "questionnaire_id": loaded.questionnaire.id,
        "questionnaire_sha256": loaded.sha256,
        "occasion": loaded.questionnaire.when,
        "after_index": after_index,
        "block": after_index,
        "controller": controller,
        "practice": practice,
        "item_id": item,
        "kind": "likert",
        "value_number": None if value is None else float(value),
        "value_text": text,
        "duration_s": 1.0,
    }


# 'aggressive' after two blocks of each controller; participant means and mixed - conventional:
# p1 conv (2+4)/2=3   mixed (5+5)/2=5    +2
# p2 conv 3           mixed (4+5)/2=4.5  +1.5
# p3 conv 1.5         mixed 2            +0.5
# p4 conv 4           mixed 6.5          +2.5
# p5 conv 2.5         mixed 6.5          +4
# p6 conv 5           mixed 4            -1
AGGRESSIVE = {
    "p1": ([2, 4], [5, 5]),
    "p2": ([3, 3], [4, 5]),
    "p3": ([1, 2], [2, 2]),
    "p4": ([4, 4], [7, 6]),
    "p5": ([2, 3], [6, 7]),
    "p6": ([5, 5], [4, 4]),
}


def robot_answers() -> list[dict]:
    rows = []
    for pid, (conventional, mixed) in AGGRESSIVE.items():
        for block, (c, m) in enumerate(zip(conventional, mixed, strict=True)):
            rows.append(answer(pid, "conventional", 2 * block, "aggressive", c))
            rows.append(answer(pid, "mixed", 2 * block + 1, "aggressive", m))
    rows.append(answer("p1", "conventional", 0, "fair", 7, practice=True))  # practice: left out
    rows.append(answer("p7", "conventional", 0, "aggressive", 1))  # withdrew: left out
    rows.append(answer("p1", "mixed", 1, "fair", None))  # skipped
    return rows


def item(result: dict, questionnaire: str, item_id: str) -> dict:
    q = next(q for q in result["questionnaires"] if q["questionnaire_id"] == questionnaire)
    return next(i for i in q["items"] if i["id"] == item_id)


def test_each_item_is_averaged_per_participant_then_across_them_with_the_paired_exact_wilcoxon():
    people = [{"id": f"p{i}", "status": "active"} for i in range(1, 7)] + [
        {"id": "p7", "status": "withdrawn"}
    ]
    result = questionnaire_results(robot_answers(), [definition_row(ROBOT)], people)
    assert result["excluded"] == {"practice": 1, "withdrawn": 1, "skipped": 1}
    aggressive = item(result, "robot_behaviour", "aggressive")
    conventional, mixed = aggressive["per_controller"]
    assert conventional["controller"] == "conventional" and mixed["controller"] == "mixed"
    assert conventional["n"] == mixed["n"] == 6 and conventional["answers"] == mixed["answers"] == 12
    assert conventional["mean"] == pytest.approx(19 / 6)  # (3 + 3 + 1.5 + 4 + 2.5 + 5) / 6
    assert mixed["mean"] == pytest.approx(28.5 / 6)  # (5 + 4.5 + 2 + 6.5 + 6.5 + 4) / 6
    means = [3, 3, 1.5, 4, 2.5, 5]
    half = stats.t.ppf(0.975, 5) * statistics.stdev(means) / math.sqrt(6)
    assert (conventional["ci_low"], conventional["ci_high"]) == pytest.approx((19 / 6 - half, 19 / 6 + half))
    (test,) = aggressive["tests"]
    # |d| ranks 0.5:1, 1:2, 1.5:3, 2:4, 2.5:5, 4:6; W- = 2 (p6). Sign patterns with a rank sum
    # <= 2: {}, {1}, {2}: p = 2 * 3 / 2^6
    assert (test["first"], test["second"], test["n"], test["statistic"]) == ("conventional", "mixed", 6, 2.0)
    assert test["variant"] == "exact" and test["p_value"] == pytest.approx(6 / 64)
    assert test["participants"] == 6
    fair = item(result, "robot_behaviour", "fair")
    assert [c["n"] for c in fair["per_controller"]] == [
        0,
        0,
    ]  # the practice answer and the skip count nowhere


def test_the_raw_tlx_is_the_unweighted_mean_of_the_six_scales_where_all_six_are_answered():
    scales = ("mental", "physical", "temporal", "performance", "effort", "frustration")
    rows = []
    for controller, after, values in (
        ("conventional", 0, (50, 20, 40, 10, 60, 30)),  # mean 210 / 6 = 35
        ("mixed", 1, (70, 30, 50, 20, 80, 50)),  # mean 300 / 6 = 50
    ):
        rows += [
            answer("p1", controller, after, s, v, loaded=TLX) for s, v in zip(scales, values, strict=True)
        ]
    rows += [answer("p1", "mixed", 3, s, 100, loaded=TLX) for s in scales[:5]]  # frustration missing
    result = questionnaire_results(rows, [definition_row(TLX)], [{"id": "p1", "status": "active"}])
    raw = item(result, "nasa_tlx", "raw_tlx")
    assert raw["score"] is True
    assert [c["mean"] for c in raw["per_controller"]] == [35.0, 50.0]
    assert [c["answers"] for c in raw["per_controller"]] == [1, 1]  # the incomplete occasion is no score
    mental = item(result, "nasa_tlx", "mental")
    assert [c["mean"] for c in mental["per_controller"]] == [50.0, 85.0]  # mixed (70 + 100) / 2
    assert mental["scale"] == [0, 100] and mental["anchors"] == ["Very low", "Very high"]


def test_the_results_of_a_database_read_what_the_store_wrote(tmp_path):
    with Store(tmp_path / "r.db") as store:
        for pid in AGGRESSIVE:
            store.create_participant(pid, plan=make_plan(0, practice=0, trials_per_controller=2, seed=1))
        store.register_questionnaires([{**definition_row(ROBOT), "source": "robot"}])
        for row in robot_answers():
            if (
                row["participant_id"] in AGGRESSIVE
                and not row["practice"]
                and row["value_number"] is not None
            ):
                store.add_answer(row)
    result = questionnaire_results_of_db(tmp_path / "r.db")
    test = item(result, "robot_behaviour", "aggressive")["tests"][0]
    assert test["p_value"] == pytest.approx(6 / 64)


def test_the_study_report_shows_each_item_by_controller_with_its_paired_test(tmp_path):
    from app.study.report import write_report

    with Store(tmp_path / "r.db") as store:
        for pid in AGGRESSIVE:
            store.create_participant(pid, plan=make_plan(0, practice=0, trials_per_controller=2, seed=1))
        store.register_questionnaires([{**definition_row(ROBOT), "source": "robot"}])
        for row in robot_answers():
            if (
                row["participant_id"] in AGGRESSIVE
                and not row["practice"]
                and row["value_number"] is not None
            ):
                store.add_answer(row)
    html = write_report(tmp_path / "r.db", tmp_path / "report").read_text()
    section = html[html.index('<section id="questionnaires">') :]
    section = section[: section.index("</section>")]
    table = section[section.index('data-role="robot_behaviour"') :]
    row = next(r for r in table.split("<tr>") if "aggressive" in r.lower())
    # conventional: the participants' means 3, 3, 1.5, 4, 2.5, 5 -> 19/6; mixed 28.5/6; p = 6/64
    assert f"{19 / 6:.2f} [" in row and f"{28.5 / 6:.2f} [" in row
    assert f"p {6 / 64:.4f}" in row

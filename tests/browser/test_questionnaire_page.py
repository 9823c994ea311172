"""A scripted participant answers the questionnaires in chromium: keyboard, a gamepad, a reload.

Real ``racelab serve`` parts (uvicorn, the live session, SQLite) and Debian's chromium; every
answer is checked in the stored rows, each wait reads the page or the database.
"""

from __future__ import annotations

import httpx

from app.questionnaires.results import questionnaire_results_of_db
from app.serve_process import new_database, start_server_process, stop_server_process
from tests.support.browser import artifact
from tests.support.join_page import (
    agree,
    create_participant,
    database,
    next_frames,
    open_page,
    participant_row,
    press_pad_button,
    set_pad,
    wait_for,
    wait_phase,
)
from tests.support.live import free_port

QUESTIONNAIRES = """
questionnaires:
  - id: race
    title: About that race
    intro: Think of the race you just drove.
    when: after_trial
    items:
      - id: fun
        kind: likert
        text: The race was fun.
        points: 5
        anchors: [Strongly disagree, Strongly agree]
      - id: effort
        kind: slider
        text: How hard did you have to work?
        anchors: [Very low, Very high]
        step: 10
      - id: plan
        kind: choice
        text: How did you try to pass?
        options: [On the left, On the right, I did not try]
  - id: final
    title: Last questions
    when: end
    items:
      - id: comments
        kind: text
        text: Is there anything you want to tell us?
        max_length: 200
      - id: again
        kind: likert
        text: I would like to race again.
        points: 7
        anchors: [Not at all, Very much]
        required: false
"""

STANDARD_PAD = "Xbox 360 Controller (STANDARD GAMEPAD Vendor: 045e Product: 028e)"


def answers(server) -> list[tuple]:
    rows = database(server).execute("select * from answers order by id").fetchall()
    return [
        (r["questionnaire_id"], r["after_index"], r["item_id"], r["value_number"], r["value_text"])
        for r in rows
    ]


def wait_answers(server, n: int) -> list[tuple]:
    return wait_for(lambda: (rows := answers(server)) and len(rows) >= n and rows, what=f"{n} stored answers")


def shown_item(page) -> str:
    return page.evaluate("() => window.__racelab.questionnaire && window.__racelab.questionnaire.next_item")


def wait_item(page, item: str) -> None:
    wait_for(
        lambda: page.is_visible("#screen-questionnaire") and shown_item(page) == item,
        page=page,
        what=f"item {item} on the page",
        message=lambda: page.inner_text("body")[:300],
    )


def race_keyboard_participant_to_questions(page, trial: int) -> None:
    wait_phase(page, "ready", trial=trial)
    page.keyboard.press("Enter")
    wait_for(
        lambda: page.is_visible("#screen-questionnaire"), page=page, timeout=60, what="the questionnaire"
    )


def test_a_participant_answers_with_keys_and_a_gamepad_and_a_reload_resumes(
    browser, live_server_factory, tmp_path
):
    spec = tmp_path / "questions.yaml"
    spec.write_text(QUESTIONNAIRES)
    server = live_server_factory(
        questionnaires=spec,
        tick_pause_ms=50.0,
        max_stale_share=1.0,
        settings_overrides=["trial.duration_s=3"],
    )
    made = create_participant(server, "ask01", practice=0, trials_per_controller=1)
    page = open_page(browser, server.http + made["join_url"])
    agree(page)
    for key in ("ArrowLeft", "ArrowRight", "ArrowUp", "ArrowDown"):
        page.keyboard.press(key)
    next_frames(page)
    page.click("#check-keyboard-continue")
    page.wait_for_selector("#screen-race:not([hidden])")

    race_keyboard_participant_to_questions(page, trial=1)
    wait_item(page, "fun")
    assert page.inner_text("#q-title") == "About that race"
    assert page.inner_text("#q-text") == "The race was fun."
    assert page.inner_text("#q-progress") == "Question 1 of 3"
    page.keyboard.press("Enter")  # nothing chosen: said, nothing stored
    assert page.inner_text("#q-message") == "Please choose an answer first."
    assert answers(server) == []
    # the focus starts on the first point; each arrow key moves the choice one point on
    assert page.evaluate("() => document.activeElement.value") == "1"
    for _ in range(3):
        page.keyboard.press("ArrowRight")
    page.screenshot(path=artifact("questionnaire-likert.png"))
    page.keyboard.press("Enter")
    assert wait_answers(server, 1) == [("race", 0, "fun", 4.0, None)]

    wait_item(page, "effort")
    page.keyboard.press("Enter")  # the slider was not moved yet
    assert page.inner_text("#q-message") == "Please move the slider to your answer first."
    page.keyboard.press("ArrowRight")  # 50 -> 60 -> 70 in steps of 10
    page.keyboard.press("ArrowRight")
    assert page.inner_text("#q-slider-value").startswith("70 ")
    page.screenshot(path=artifact("questionnaire-slider.png"))
    page.keyboard.press("Enter")
    assert wait_answers(server, 2)[-1] == ("race", 0, "effort", 70.0, None)

    # the choice with a standard gamepad: d-pad down twice, then A
    wait_item(page, "plan")
    page.evaluate("(id) => window.__fakePad.plug(id, 'standard', [0, 0, 0, 0], 17)", STANDARD_PAD)
    next_frames(page)
    press_pad_button(page, 13)
    press_pad_button(page, 13)
    assert page.evaluate("() => document.activeElement.value") == "On the right"
    page.screenshot(path=artifact("questionnaire-choice-gamepad.png"))
    press_pad_button(page, 0)
    assert wait_answers(server, 3)[-1] == ("race", 0, "plan", None, "On the right")

    # back to the races: no start before, the next trial after
    race_keyboard_participant_to_questions(page, trial=2)
    wait_item(page, "fun")
    page.keyboard.press("ArrowRight")  # from the first point to the second
    page.keyboard.press("Enter")
    assert wait_answers(server, 4)[-1] == ("race", 1, "fun", 2.0, None)
    wait_item(page, "effort")

    page.reload()  # resumes at the first unanswered item, without the input check
    wait_item(page, "effort")
    assert page.inner_text("#q-progress") == "Question 2 of 3"
    page.keyboard.press("ArrowLeft")  # 50 -> 40
    page.keyboard.press("Enter")
    wait_item(page, "plan")
    page.keyboard.press("ArrowDown")  # from the first option to the second
    page.keyboard.press("ArrowDown")  # and the third
    page.keyboard.press("Enter")
    assert wait_answers(server, 6)[-2:] == [
        ("race", 1, "effort", 40.0, None),
        ("race", 1, "plan", None, "I did not try"),
    ]

    wait_item(page, "comments")
    assert page.inner_text("#q-title") == "Last questions"
    page.keyboard.type("The robot blocked well.")
    page.screenshot(path=artifact("questionnaire-text.png"))
    page.keyboard.press("Tab")  # to Next
    page.keyboard.press("Enter")
    wait_item(page, "again")
    assert page.is_visible("#q-skip")
    page.keyboard.press("Tab")  # the optional item: from its points to Next, then to Skip
    page.keyboard.press("Tab")
    assert page.evaluate("() => document.activeElement.id") == "q-skip"
    page.keyboard.press("Enter")
    page.wait_for_selector("#screen-thanks:not([hidden])")
    assert answers(server)[-2:] == [
        ("final", 1, "comments", None, "The robot blocked well."),
        ("final", 1, "again", None, None),
    ]
    durations = [r["duration_s"] for r in database(server).execute("select duration_s from answers")]
    assert all(d > 0 for d in durations)
    assert participant_row(server, "ask01")["status"] == "done"
    assert page.errors == []


def test_the_shipped_templates_from_a_real_racelab_serve(browser, tmp_path):
    db = tmp_path / "racelab.db"
    token = new_database(db)
    port = free_port()
    options = ("--no-viser", "--clock", "simulated", "--tick-pause-ms", "50", "--countdown", "0.4")
    options += ("--max-stale-share", "1", "--set", "trial.duration_s=3", "--questionnaires", "nasa-tlx,robot")
    server = start_server_process(db, port, *options)
    try:
        base = f"http://127.0.0.1:{port}"
        made = httpx.post(
            f"{base}/api/participants",
            json={"id": "tlx01", "practice": 0, "trials_per_controller": 1},
            headers={"Authorization": f"Bearer {token}"},
            timeout=30,
        )
        assert made.status_code == 201, made.text
        controller = made.json()["plan"]["trials"][0]["controller"]
        page = open_page(browser, base + made.json()["join_url"])
        agree(page)
        for key in ("ArrowLeft", "ArrowRight", "ArrowUp", "ArrowDown"):
            page.keyboard.press(key)
        next_frames(page)
        page.click("#check-keyboard-continue")
        race_keyboard_participant_to_questions(page, trial=1)

        # raw NASA-TLX after the block (each trial of an alternating plan is its own block)
        wait_item(page, "mental")
        assert page.inner_text("#q-title") == "How demanding was it?"
        # the first slider with a standard pad's stick: the first push sets the middle, the next moves a step
        page.evaluate("(id) => window.__fakePad.plug(id, 'standard', [0, 0, 0, 0], 17)", STANDARD_PAD)
        next_frames(page)
        for _ in range(2):
            set_pad(page, axes={0: 1.0})
            set_pad(page, axes={0: 0.0})
        assert page.inner_text("#q-slider-value").startswith("55 ")
        press_pad_button(page, 0)
        # the other five with the keyboard: from 50, each arrow key a step of 5
        presses = {"physical": 2, "temporal": -2, "performance": 6, "effort": 0, "frustration": -10}
        for scale, n in presses.items():
            wait_item(page, scale)
            if scale == "performance":
                assert page.inner_text("#q-control .slider-ends") == "Perfect\nFailure"
                page.screenshot(path=artifact("questionnaire-nasa-tlx.png"))
            page.keyboard.press("ArrowLeft" if n <= 0 else "ArrowRight")  # sets 45 or 55
            page.keyboard.press("ArrowRight" if n <= 0 else "ArrowLeft")  # back to 50
            for _ in range(abs(n)):
                page.keyboard.press("ArrowRight" if n > 0 else "ArrowLeft")
            page.keyboard.press("Enter")
        # the robot's behaviour: four 7-point items
        wait_item(page, "aggressive")
        page.screenshot(path=artifact("questionnaire-robot.png"))
        for item, points in (("aggressive", 6), ("predictable", 2), ("fair", 5), ("hard_to_pass", 7)):
            wait_item(page, item)
            for _ in range(points - 1):
                page.keyboard.press("ArrowRight")
            page.keyboard.press("Enter")
        wait_phase(page, "ready", trial=2)
        assert page.is_visible("#screen-race")
        assert page.errors == []
    finally:
        stop_server_process(server)
    results = questionnaire_results_of_db(db)
    tlx = next(q for q in results["questionnaires"] if q["questionnaire_id"] == "nasa_tlx")
    means = {
        i["id"]: {c["controller"]: c["mean"] for c in i["per_controller"]}[controller] for i in tlx["items"]
    }
    expected = {
        "mental": 55,
        "physical": 60,
        "temporal": 40,
        "performance": 80,
        "effort": 50,
        "frustration": 0,
    }
    assert means == {**expected, "raw_tlx": sum(expected.values()) / 6}  # 285 / 6 = 47.5
    robot = next(q for q in results["questionnaires"] if q["questionnaire_id"] == "robot_behaviour")
    assert {
        i["id"]: {c["controller"]: c["mean"] for c in i["per_controller"]}[controller] for i in robot["items"]
    } == {
        "aggressive": 6,
        "predictable": 2,
        "fair": 5,
        "hard_to_pass": 7,
    }

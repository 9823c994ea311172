"""The dashboard's results view shows each questionnaire item's mean per controller and the paired
test, in chromium against a real server whose answers went through the real store."""

from __future__ import annotations

from tests.questionnaires.test_questionnaire_results import AGGRESSIVE, ROBOT, definition_row, robot_answers
from tests.support.browser import artifact


def test_the_results_view_lists_each_item_by_controller_with_the_wilcoxon_p(browser, live_server_factory):
    server = live_server_factory(questionnaires="robot")
    with server.client() as http:
        for pid in AGGRESSIVE:
            made = http.post("/api/participants", json={"id": pid, "practice": 0, "trials_per_controller": 2})
            assert made.status_code == 201, made.text
    store = server.state.store
    assert [d["sha256"] for d in store.list_questionnaires()] == [definition_row(ROBOT)["sha256"]]
    for row in robot_answers():
        if row["participant_id"] in AGGRESSIVE:
            store.add_answer(row)
    page = browser.new_page(viewport={"width": 1280, "height": 900})
    errors: list[str] = []
    page.on("pageerror", lambda error: errors.append(str(error)))
    page.goto(f"{server.http}/dashboard")
    page.fill("#token-input", server.token)
    page.click("#login-form button")
    page.wait_for_selector("#tab-participants:not([hidden])")
    page.click("#tabs [data-tab=results]")
    row = page.locator("table[data-questionnaire=robot_behaviour] tr[data-item=aggressive]")
    row.wait_for()
    cells = row.locator("td").all_inner_texts()
    # conventional (3 + 3 + 1.5 + 4 + 2.5 + 5) / 6 = 3.17, mixed 28.5 / 6 = 4.75; exact p 6 / 64 = 0.094
    assert cells[1] == "likert 1–7"
    assert cells[2].startswith("3.17 [") and cells[2].endswith("(n 6)")
    assert cells[3].startswith("4.75 [") and cells[3].endswith("(n 6)")
    assert cells[4] == "0.094"
    assert "1 answer(s) about practice" in page.inner_text("#questionnaire-results")
    page.locator("#questionnaire-results").screenshot(path=artifact("dashboard-questionnaires.png"))
    assert errors == []
    page.close()

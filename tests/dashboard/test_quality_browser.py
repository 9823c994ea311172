"""The results view's data quality table in chromium: each human trial's shares, the rule it failed
and why it is out, as the server stored them."""

from __future__ import annotations

import pytest

from app.live.input_health import TrialQuality
from app.race.exclusion import ExclusionRules
from tests.support.browser import artifact
from tests.support.dashboard_page import dashboard_page, log_in


@pytest.fixture
def page(browser):
    with dashboard_page(browser, width=1400, height=900) as page:
        yield page


def test_the_results_view_lists_each_trials_quality(page, live_server_factory):
    server = live_server_factory()
    store = server.state.store
    with server.client() as http:
        assert (
            http.post(
                "/api/participants", json={"id": "q01", "practice": 0, "trials_per_controller": 1}
            ).status_code
            == 201
        )
    rules = ExclusionRules.from_mapping({"max_hidden_share": 0.1})
    ids = []
    for hidden in (25, 0):  # 25 of 100 ticks hidden: invalid; then a clean one
        quality = TrialQuality(late_tick_s=0.05)
        for tick in range(100):
            page_report = {"received_s": 0.0, "visible": tick >= hidden, "focused": True}
            quality.count(stale=False, late_s=0.0, connection=1, page=page_report, now_s=1.0)
        record = quality.record(100, rules)
        trial = store.start_trial(
            participant_id="q01",
            plan_index=0,
            practice=False,
            controller="mixed",
            opponent_kind="human",
            seed=1,
            settings={},
            code_version="test",
            input_source="browser",
        )
        store.finish_trial(
            trial,
            outcome="blocked",
            time_s=20.0,
            final_gap=1.0,
            lateness=None,
            input_health=record,
            mpc=None,
            invalid_reason=None if record["valid"] else "hidden",
        )
        ids.append(trial)
    store.flush()
    log_in(page, server)
    page.click("#tabs [data-tab=results]")
    bad = page.locator(f"#quality-table tr[data-trial='{ids[0]}']")
    bad.wait_for()
    cells = bad.locator("td").all_text_contents()
    assert (
        cells[4] == "invalid"
        and cells[8] == "25.0 %"
        and cells[12] == "max_hidden_share"
        and cells[13] == "invalid"
    )
    good = page.locator(f"#quality-table tr[data-trial='{ids[1]}'] td").all_text_contents()
    assert good[4] == "finished" and good[8] == "0.0 %" and good[12] == "" and good[13] == ""
    assert "max_hidden_share 0.1" in page.text_content("#quality-rules")
    assert "rules failed: max_hidden_share 1" in page.text_content("#participant-analysis")
    page.locator("#quality-table").scroll_into_view_if_needed()
    page.screenshot(path=artifact("dashboard-quality.png"))
    assert page.errors == []

"""The dashboard's "Erase data…" in chromium: the confirmation names the participant and needs their
id typed; then the row shows the 'deleted' tombstone and the database holds none of their data."""

from __future__ import annotations

import sqlite3

import pytest

from tests.support.browser import artifact
from tests.support.dashboard_page import dashboard_page, log_in
from tests.support.driver import SHORT_TRIALS


@pytest.fixture
def page(browser):
    with dashboard_page(browser, width=1500) as page:
        yield page


def test_erasing_a_participants_data_from_the_dashboard(page, live_server_factory):
    server = live_server_factory(settings_overrides=SHORT_TRIALS)
    with server.client() as http:
        made = http.post("/api/participants", json={"id": "e07", "practice": 0, "trials_per_controller": 1})
        assert made.status_code == 201
        http.patch("/api/participants/e07", json={"notes": "erase these notes"})
    store = server.state.store
    trial = store.start_trial(
        participant_id="e07",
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
        trial, outcome="blocked", time_s=20.0, final_gap=1.0, lateness=None, input_health=None, mpc=None
    )
    store.flush()

    log_in(page, server)
    page.click("[data-erase=e07]")
    warning = page.text_content("[data-role=erase-warning]")
    assert "of e07 from the database file" in warning and "'deleted' tombstone" in warning
    page.fill("[aria-label='confirm erasing e07']", "e7")  # mistyped: refused, nothing erased
    page.click("[data-erase-confirm=e07]")
    page.wait_for_selector("#participants-table .error:has-text('confirm')")
    db = sqlite3.connect(server.config.db)
    assert db.execute("select count(*) from trials").fetchone()[0] == 1
    page.screenshot(path=artifact("dashboard-erase-confirm.png"))
    page.fill("[aria-label='confirm erasing e07']", "e07")
    page.click("[data-erase-confirm=e07]")
    page.wait_for_selector(
        "#participants-table tr[data-participant=e07] [data-role=status]:has-text('deleted')"
    )
    assert db.execute("select count(*) from trials").fetchone()[0] == 0
    assert db.execute("select status, notes from participants where id = 'e07'").fetchone() == ("deleted", "")
    assert page.locator("[data-erase=e07]").is_disabled()
    page.screenshot(path=artifact("dashboard-erased.png"))
    assert page.errors == []

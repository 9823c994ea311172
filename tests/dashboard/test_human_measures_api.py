"""The human measures of a raced trial served with its telemetry and summarised in the results,
against the stored ticks read straight from the SQLite file."""

from __future__ import annotations

import sqlite3

import pytest

from tests.dashboard.test_dashboard_browser import log_in, page  # noqa: F401 - the page fixture
from tests.support.browser import artifact
from tests.support.driver import SHORT_TRIALS, ScriptedParticipant
from tests.support.join_page import create_participant
from tests.support.live import give_consent


def test_a_raced_trial_serves_its_measures_and_the_results_summarise_them(raced):
    db = sqlite3.connect(raced.server.config.db)
    (trial_id,) = db.execute(
        "SELECT id FROM trials WHERE participant_id = 'p01' AND status = 'finished' ORDER BY id"
    ).fetchone()
    ticks = [
        {"ego_x": r[0], "ego_y": r[1], "opponent_x": r[2], "opponent_y": r[3]}
        for r in db.execute(
            "SELECT ego_x, ego_y, opponent_x, opponent_y FROM ticks WHERE trial_id = ? ORDER BY step",
            [trial_id],
        )
    ]
    db.close()
    gaps = [t["ego_x"] - t["opponent_x"] for t in ticks]
    served = raced.http.get(f"/api/trials/{trial_id}/telemetry").json()["measures"]
    assert served["closest_gap_m"] == pytest.approx(min(gaps))
    assert served["alongside_s"] == pytest.approx(0.2 * sum(abs(g) < 0.3 for g in gaps))
    summary = raced.http.get("/api/results").json()["human_measures"]
    assert summary["trials"] >= 1 and set(summary["measures"]) == {
        "closest_gap_m",
        "closest_distance_m",
        "alongside_s",
        "passing_attempts",
    }


def test_the_trial_page_plots_the_participants_inputs_and_names_the_measures(page, live_server_factory):  # noqa: F811
    server = live_server_factory(settings_overrides=SHORT_TRIALS)
    token = give_consent(
        server.http, create_participant(server, "h1", practice=0, trials_per_controller=1)["token"]
    )
    ScriptedParticipant(f"{server.ws}?token={token}", trials=1, wait_for_go=False).start().join()
    server.state.store.flush()
    (trial_id,) = (
        sqlite3.connect(server.config.db)
        .execute("SELECT id FROM trials WHERE status = 'finished'")
        .fetchone()
    )
    with server.client() as http:
        measures = http.get(f"/api/trials/{trial_id}/telemetry").json()["measures"]
    log_in(page, server)
    page.click("#tabs [data-tab=trials]")
    page.click(f"#trials-table tr[data-trial='{trial_id}']")
    chart = page.wait_for_selector("svg[data-role=inputs-chart]")
    assert {p.get_attribute("data-series") for p in chart.query_selector_all("path[data-series]")} == {
        "steering",
        "throttle",
        "brake",
    }
    text = page.text_content("[data-role=human-measures]")
    assert f"closest gap {measures['closest_gap_m']:.2f} m" in text.lower()
    assert f"{measures['passing_attempts']} passing attempt" in text
    page.locator("svg[data-role=inputs-chart]").screenshot(path=artifact("trial-inputs-chart.png"))
    page.click("#tabs [data-tab=results]")
    table = page.wait_for_selector("table[data-role=human-measures]")
    rows = table.query_selector_all("tbody tr")
    assert [r.get_attribute("data-item") for r in rows] == [
        "closest_gap_m",
        "closest_distance_m",
        "alongside_s",
        "passing_attempts",
    ]
    assert page.errors == []
    page.locator("#human-measures").screenshot(path=artifact("results-human-measures.png"))

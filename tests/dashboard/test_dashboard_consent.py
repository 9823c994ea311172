"""The dashboard in chromium: the consent text's placeholders, the export's single files, errors that
go once a later action succeeds, an abort question that waits for its answer, and the paper's rates
drawn on simulated groups only."""

from __future__ import annotations

import re
import time

import pytest

from app.server.consent import TEMPLATE
from tests.dashboard.test_dashboard_browser import log_in
from tests.server.test_consent_placeholders import bracketed, filled
from tests.support.browser import artifact
from tests.support.dashboard_page import dashboard_page
from tests.support.driver import SHORT_TRIALS, ScriptedParticipant
from tests.support.join_page import database, wait_for
from tests.support.live import give_consent


@pytest.fixture
def page(browser):
    with dashboard_page(browser, downloads=True) as page:
        yield page


def create(page, pid: str) -> None:
    page.fill("#new-participant [name=id]", pid)
    page.fill("#new-participant [name=practice]", "0")
    page.fill("#new-participant [name=trials_per_controller]", "1")
    page.click("#new-participant button[type=submit]")
    page.wait_for_selector(f"#participants-table tr[data-participant={pid}]")


def test_placeholders_export_files_and_an_error_that_a_later_success_clears(page, live_server_factory):
    server = live_server_factory()
    log_in(page, server)
    warning = page.locator("#consent-warning")
    assert warning.is_visible()
    count = len(bracketed(TEMPLATE.read_text(encoding="utf-8")))
    assert f"consent_template.md) has {count} unfilled placeholders" in warning.text_content()
    assert (
        "[NAME OF THE RESEARCHER]" in warning.text_content() and "--strict-consent" in warning.text_content()
    )

    # a failed action shows in the banner, and goes once a later action succeeded
    create(page, "p01")
    with server.client() as http:
        assert http.delete("/api/participants/p01?confirm=p01").status_code == 200
    page.once("dialog", lambda dialog: dialog.accept())
    page.click("[data-relink=p01]")  # the participant is gone: 404
    page.wait_for_selector("#error-banner:not([hidden])")
    assert "p01" in page.text_content("#error-banner")
    page.screenshot(path=str(artifact("dashboard-error-banner.png")))
    create(page, "p02")
    assert page.is_hidden("#error-banner")
    page.fill("#new-participant [name=id]", "p02")  # again: the form's own error line
    page.click("#new-participant button[type=submit]")
    wait_for(lambda: page.text_content("#participant-error"), what="the form's error", page=page)
    page.once("dialog", lambda dialog: dialog.accept())
    page.click("[data-relink=p02]")  # another action succeeds: the old error goes
    wait_for(lambda: page.text_content("#participant-error") == "", what="the error cleared", page=page)

    # every single file the server lists, inputs.csv among them, downloads
    with server.client() as http:
        listed = http.get("/api/dashboard/server").json()["export_files"]
    page.click("#tabs [data-tab=export]")
    shown = page.eval_on_selector_all("#export-files [data-file]", "links => links.map(a => a.dataset.file)")
    assert shown == listed and "inputs.csv" in shown and "inputs.json" in shown
    with page.expect_download() as download:
        page.click("[data-file='inputs.csv']")
    assert download.value.suggested_filename == "inputs.csv"
    assert page.text_content("#export-status").startswith("Exported inputs.csv")
    page.screenshot(path=str(artifact("dashboard-export-files.png")), full_page=True)
    assert page.errors == []


def test_a_filled_in_consent_text_shows_no_warning(page, live_server_factory, tmp_path):
    form = tmp_path / "ours.md"
    form.write_text(filled(TEMPLATE.read_text(encoding="utf-8")), encoding="utf-8")
    server = live_server_factory(consent=form)
    log_in(page, server)
    page.wait_for_selector("#tab-participants:not([hidden])")
    assert page.is_hidden("#consent-warning")


def test_the_abort_question_stays_until_answered_or_escape(page, live_server_factory):
    server = live_server_factory(settings_overrides=SHORT_TRIALS, tick_pause_ms=50.0)
    with server.client() as http:
        created = http.post(
            "/api/participants", json={"id": "p01", "practice": 0, "trials_per_controller": 1}
        )
    token = give_consent(server.http, created.json()["token"])
    driver = ScriptedParticipant(f"{server.ws}?token={token}").start()
    log_in(page, server)
    page.click("#tabs [data-tab=live]")
    page.wait_for_selector("[data-session=p01][data-phase=ready]")
    driver.go.set()
    wait_for(
        lambda: getattr(server.state.sessions.sessions.get("p01"), "phase", None) == "running", interval=0.005
    )
    with server.client() as http:  # paused, the race cannot end while the question waits
        assert http.post("/api/sessions/p01/pause").status_code == 200
    card = page.locator("[data-session=p01]")
    page.wait_for_selector("[data-session=p01][data-paused='1']")
    card.locator("[data-action=abort]").click()
    question = card.locator("[role=alertdialog]")
    assert question.is_visible() and card.locator("[data-action=abort]").is_hidden()
    assert page.evaluate("() => document.activeElement.dataset.action") == "abort-cancel"

    def redrawn_for(seconds: float) -> None:
        """Wait until the Live tab has redrawn its cards (its "updated" line, pushed on a change and
        at least every 2 s) over ``seconds`` [s] of this test's clock, at least three times."""
        seen: dict[str, float] = {}

        def long_enough() -> bool:
            seen.setdefault(page.text_content("#live-updated") or "", time.monotonic())
            return len(seen) >= 3 and max(seen.values()) - min(seen.values()) >= seconds

        wait_for(long_enough, what=f"the cards redrawn over {seconds} s", page=page)

    redrawn_for(6.5)  # longer than the old question lived (6 s)
    assert question.is_visible()
    page.screenshot(path=str(artifact("dashboard-live-abort-question.png")), full_page=True)
    page.keyboard.press("Escape")
    assert question.is_hidden() and card.locator("[data-action=abort]").is_visible()
    card.locator("[data-action=abort]").click()
    card.locator("[data-action=abort-cancel]").click()
    assert question.is_hidden()
    assert server.state.sessions.sessions["p01"].phase == "running"  # nothing was aborted
    card.locator("[data-action=abort]").click()
    card.locator("[data-action=abort-confirm]").click()
    wait_for(
        lambda: [tuple(r) for r in database(server).execute("select status from trials")] == [("aborted",)],
        what="the trial stored aborted",
    )
    page.wait_for_selector("[data-session=p01][data-phase=ready]")
    assert question.is_hidden()
    driver.go.clear()
    assert page.errors == []


GROUPS = """(() => {
  const cell = (controller, rate, paper) => ({
    controller, n: 10, paper: { blocking: paper, clean: null, collision: null, overtake: paper === null ? null : 1 - paper },
    rates: Object.fromEntries(["blocking", "clean", "collision", "overtake"].map((m) => [m, { count: 5, rate, ci_low: rate - 0.2, ci_high: rate + 0.1 }])),
  });
  return [
    { group: "level0", opponent: "level0", participant_id: null, tests: [], cells: [cell("conventional", 0.9, 1.0), cell("mixed", 0.8, 1.0)] },
    { group: "random", opponent: "random", participant_id: null, tests: [], cells: [cell("conventional", 0.7, 0.94), cell("mixed", 0.75, 0.965)] },
    { group: "human", opponent: "human", participant_id: null, tests: [], cells: [cell("conventional", 0.5, 0.795), cell("mixed", 0.6, 0.91)] },
    { group: "human:p01", opponent: "human", participant_id: "p01", tests: [], cells: [cell("conventional", 0.5, 0.795), cell("mixed", 0.6, 0.91)] },
  ];
})()"""


@pytest.mark.parametrize("metric", ["blocking", "overtake"])
def test_the_papers_rates_are_drawn_on_simulated_groups_only(page, live_server, metric):
    page.goto(f"{live_server.http}/dashboard")
    drawn = page.evaluate(
        f"""async () => {{
      const {{ rateChart }} = await import('/static/dashboard/charts.js');
      const svg = rateChart({GROUPS}, '{metric}', {{ width: 900 }});
      document.body.replaceChildren(svg);
      return [...svg.querySelectorAll('[data-role=paper]')].map((d) => [d.dataset.group, d.dataset.controller, d.getAttribute('d')]);
    }}"""
    )
    assert [(group, controller) for group, controller, _ in drawn] == [
        ("level0", "conventional"),
        ("level0", "mixed"),
        ("random", "conventional"),
        ("random", "mixed"),
    ]
    assert page.locator("svg text", has_text="the paper's rate").count() == 1  # its legend entry
    # the random opponent's diamonds sit at the paper's rates: centre y of the path on the 0-100 % axis
    centres = [
        float(re.findall(r"[-\d.]+", d)[3]) for _, _, d in drawn
    ]  # "Mx,y-rLx+r,y...": y of the 2nd point
    assert centres[2] > centres[3] if metric == "blocking" else centres[2] < centres[3]  # 94 % below 96.5 %
    page.screenshot(path=str(artifact(f"dashboard-paper-rates-{metric}.png")), full_page=True)

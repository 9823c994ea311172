"""The trial page of a race against several chasers in chromium: the paths chart draws every
chaser's path, names each, and its timeline puts every robot where the stored ticks say."""

from __future__ import annotations

import json
import sqlite3
from concurrent.futures import ThreadPoolExecutor

import pytest

from tests.dashboard.test_dashboard_views import log_in
from tests.server.test_chased_race import race_chased
from tests.support.browser import artifact

CENTRES = """(role) => {
  const rect = document.querySelector(`#paths-chart [data-role="${role}-now"]`);
  if (!rect) return null;
  const size = Number(rect.getAttribute("width"));
  return [Number(rect.getAttribute("x")) + size / 2, Number(rect.getAttribute("y")) + size / 2];
}"""


def test_the_trial_page_draws_every_chaser_and_puts_each_where_it_was(browser, live_server_factory):
    server = live_server_factory(settings_overrides=["trial.duration_s=6"])
    server.use_lockstep_clocks()
    with ThreadPoolExecutor(1) as thread:  # Playwright's loop holds this thread
        race = thread.submit(race_chased, server, "c01", "level1+human+level2", seed=3, throttle=0.6)
        race.result(timeout=120)
    db = sqlite3.connect(server.config.db)
    db.row_factory = sqlite3.Row
    trial = db.execute("SELECT id FROM trials WHERE participant_id = 'c01'").fetchone()
    ticks = db.execute("SELECT * FROM ticks WHERE trial_id = ? ORDER BY step", [trial["id"]]).fetchall()
    assert len(ticks) > 10

    page = browser.new_page(viewport={"width": 1280, "height": 900})
    errors: list[str] = []
    page.on("pageerror", lambda error: errors.append(str(error)))
    log_in(page, server)
    page.click("#tabs [data-tab=trials]")
    page.click(f"#trials-table tr[data-trial='{trial['id']}']")
    page.wait_for_selector(f"#trial-detail[data-trial='{trial['id']}']")
    chart = page.locator("#paths-chart")
    # the participant is chaser 2: its path is the opponent's; chasers 1 and 3 are the others
    assert (
        chart.locator("[data-role=other-1]").count() == 1
        and chart.locator("[data-role=other-2]").count() == 1
    )
    legend = chart.text_content()
    assert "chaser 2: participant c01" in legend
    assert "chaser 1: level1" in legend and "chaser 3: level2" in legend

    # the timeline at a tick: every robot's drawn centre, relative to the ego's, is the stored
    # position's at the chart's one scale (the same metres per pixel along x and y)
    tick = ticks[len(ticks) // 2]
    page.evaluate("(t) => document.querySelector('#paths-chart [data-role=timeline]').show(t)", tick["t"])
    chasers = json.loads(tick["chasers"])
    ego = page.evaluate(CENTRES, "ego")
    scale = None
    for role, (x, y) in (
        ("opponent", chasers[1][:2]),
        ("other-1", chasers[0][:2]),
        ("other-2", chasers[2][:2]),
    ):
        drawn = page.evaluate(CENTRES, role)
        assert drawn is not None, role
        dx, dy = x - tick["ego_x"], y - tick["ego_y"]
        px, py = drawn[0] - ego[0], -(drawn[1] - ego[1])  # svg y grows downwards
        scale = scale or px / dx
        assert (px, py) == pytest.approx((dx * scale, dy * scale), abs=0.5), role
    assert (tick["opponent_x"], tick["opponent_y"]) == pytest.approx(chasers[1][:2])
    page.locator("#paths-chart").screenshot(path=str(artifact("trial_page_chasers.png")))
    assert errors == []

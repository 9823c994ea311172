"""The dashboard in Debian's chromium against a real server, with a scripted participant racing."""

from __future__ import annotations

import csv
import io
import json
import re
import sqlite3
import zipfile

import httpx
import pytest

from tests.support.browser import artifact
from tests.support.dashboard_page import dashboard_page
from tests.support.driver import SHORT_TRIALS, ScriptedParticipant
from tests.support.live import give_consent


@pytest.fixture
def page(browser):
    with dashboard_page(browser, downloads=True) as page:
        yield page


def log_in(page, server) -> None:
    page.goto(f"{server.http}/dashboard")
    page.fill("#token-input", "not-the-token")
    page.click("#login-form button")
    page.wait_for_selector("#login-error:has-text('not the experimenter token')")
    page.fill("#token-input", server.token)
    page.click("#login-form button")
    page.wait_for_selector("#tab-participants:not([hidden])")
    assert page.evaluate("sessionStorage.getItem('racelab.experimenterToken')") == server.token


def test_experimenter_watches_a_live_trial_then_sees_replays_and_exports_it(page, live_server_factory):
    server = live_server_factory(settings_overrides=SHORT_TRIALS)
    log_in(page, server)

    # create a participant with a plan of one trial per controller
    page.fill("#new-participant [name=id]", "p01")
    page.fill("#new-participant [name=practice]", "0")
    page.fill("#new-participant [name=trials_per_controller]", "1")
    page.fill("#new-participant [name=notes]", "browser test")
    page.click("#new-participant button[type=submit]")
    join_url = page.text_content("#join-url")
    assert join_url.startswith(f"{server.http}/join?token=")
    row = page.locator("#participants-table tr[data-participant=p01]")
    assert "0 / 2" in row.text_content()
    page.screenshot(path=artifact("dashboard-participants.png"), full_page=True)

    # a scripted participant connects; the experimenter watches, pauses and resumes the race
    token = give_consent(server.http, join_url.split("token=", 1)[1])
    driver = ScriptedParticipant(f"{server.ws}?token={token}").start()
    page.click("#tabs [data-tab=live]")
    page.wait_for_selector("[data-session=p01][data-phase=ready]")
    driver.go.set()
    card = page.locator("[data-session=p01]")
    page.wait_for_selector("[data-session=p01][data-phase=running]")
    card.locator("[data-action=pause]").click()
    page.wait_for_selector("[data-session=p01][data-paused='1']")
    assert card.locator("[data-role=phase]").text_content() == "paused"
    assert card.locator("svg rect[data-role=ego]").count() == 1
    assert card.locator("svg rect[data-role=opponent]").count() == 1
    with server.client() as http:
        paused_at = http.get("/api/sessions").json()[0]["t"]
        page.wait_for_timeout(600)
        assert http.get("/api/sessions").json()[0]["t"] == paused_at  # the race really waits
    page.screenshot(path=artifact("dashboard-live-paused.png"), full_page=True)
    card.locator("[data-action=resume]").click()
    page.wait_for_selector("[data-session=p01][data-paused='0']")
    log = driver.join()
    assert log.errors == [] and any(s["phase"] == "finished" for s in log.states)
    server.state.store.flush()
    trial = (
        sqlite3.connect(server.config.db)
        .execute("select id, controller, outcome, decision_count from trials where participant_id = 'p01'")
        .fetchone()
    )
    trial_id, controller, outcome, decisions = trial

    # the finished trial is in the results
    page.click("#tabs [data-tab=results]")
    result = page.locator(f"#per-participant-table tr[data-participant=p01][data-controller={controller}]")
    result.wait_for()
    assert result.locator("[data-role=n]").text_content() == "1"
    for group in ("human", "human p01"):
        bars = page.locator(f"#results-charts [data-chart=clean] rect[data-group='{group}']")
        assert bars.count() == 1 and bars.get_attribute("data-controller") == controller
        assert float(bars.get_attribute("data-rate")) == float(outcome == "blocked")
    page.screenshot(path=artifact("dashboard-results-one-trial.png"), full_page=True)

    # its page: belief and P_c over time, both paths, the decisions; then its replay in Viser
    page.click("#tabs [data-tab=trials]")
    page.click(f"#trials-table tr[data-trial='{trial_id}']")
    page.wait_for_selector(f"#trial-detail[data-trial='{trial_id}']")
    assert outcome in page.text_content("#trial-title")
    assert page.errors == [] and page.locator("#decisions-table tbody tr").count() == decisions, page.errors
    for series in ("P(0)", "P(1)", "P(2)", "Pc"):
        assert page.locator(f"#belief-chart path[data-series='{series}']").count() == 1
    assert page.locator("#paths-chart path[data-role=ego]").count() == 1
    # P_c of the conventional controller is 0 by design, and the page says so
    assert page.locator("#belief-chart [data-role=pc-note]").count() == int(controller == "conventional")
    # the paths view has equal scales: px per metre along x (tick labels) and across (walls 2.0 m apart)
    ticks = page.locator("#paths-chart svg text").filter(has_text=re.compile(r"^-?\d+$")).all()
    (x0, v0), (x1, v1) = [(float(t.get_attribute("x")), float(t.text_content())) for t in ticks[:2]]
    walls = [float(w.get_attribute("y1")) for w in page.locator("#paths-chart line[data-role=wall]").all()]
    track = sqlite3.connect(server.config.db).execute("select settings from trials").fetchone()[0]
    track = json.loads(track)["track"]
    across_m = track["y_max"] - track["y_min"] + track["robot_size"]
    assert (x1 - x0) / (v1 - v0) == pytest.approx(abs(walls[1] - walls[0]) / across_m, rel=0.01)
    time_s = sqlite3.connect(server.config.db).execute("select max(t) from ticks").fetchone()[0]
    assert page.locator("#paths-chart [data-mark=ego]").count() == int(time_s // 2)  # a mark every 2 s
    # the timeline under the paths is in seconds; a click at its middle puts both robots at that time
    timeline = page.locator("#paths-chart svg[data-role=timeline]")
    labels = timeline.locator("text").all_text_contents()
    assert labels[0] == "0 s" and labels[-2].endswith(" s")
    timeline.scroll_into_view_if_needed()
    box = timeline.bounding_box()
    chart_width = float(timeline.get_attribute("width"))
    middle = 62 + (chart_width - 62 - 16) / 2  # the timeline's own margins, in its units
    page.mouse.click(box["x"] + middle * box["width"] / chart_width, box["y"] + 14)
    t = float(timeline.get_attribute("data-t"))
    assert t == pytest.approx(time_s / 2, abs=0.2)
    tick = (
        sqlite3.connect(server.config.db)
        .execute("select ego_x from ticks where t <= ? order by t desc limit 1", [t + 1e-9])
        .fetchone()
    )
    ego = page.locator("#paths-chart rect[data-role=ego-now]").bounding_box()
    svg_box = page.locator("#paths-chart svg").first.bounding_box()
    x_of = lambda metres: x0 + (metres - v0) * (x1 - x0) / (v1 - v0)  # noqa: E731
    scale_px = svg_box["width"] / float(page.locator("#paths-chart svg").first.get_attribute("width"))
    assert ego["x"] + ego["width"] / 2 == pytest.approx(svg_box["x"] + x_of(tick[0]) * scale_px, abs=3)
    assert page.locator("#paths-chart [data-plan]").count() == 3
    page.click("#replay-open")
    page.wait_for_selector("#replay-frame:not([hidden])")
    assert page.get_attribute("#replay-frame", "src").startswith("/viser-client/?playbackPath=blob%3A")
    page.frame_locator("#replay-frame").locator("canvas").first.wait_for()
    deadline_ms = 30_000  # viser's client reports on the console once it has decoded the recording
    while deadline_ms > 0 and not any("File loaded!" in line for line in page.console_lines):
        page.wait_for_timeout(200)
        deadline_ms -= 200
    assert any("File loaded! Saved with Viser version" in line for line in page.console_lines), (
        page.console_lines
    )
    page.wait_for_timeout(1500)
    header = page.locator("header").bounding_box()
    block = page.locator("#replay-block").bounding_box()
    assert block["y"] >= header["y"] + header["height"]  # not under the sticky header
    assert page.locator("#replay-legend").is_visible()
    page.screenshot(path=artifact("dashboard-replay.png"))
    page.locator("#trial-detail").screenshot(path=artifact("dashboard-trial-detail.png"))
    with httpx.Client(base_url=server.http, headers={"Authorization": f"Bearer {server.token}"}) as http:
        recording = http.get(f"/api/trials/{trial_id}/replay.viser")
    assert recording.status_code == 200 and len(recording.content) > 1000

    # download the CSV export from the page
    page.click("#tabs [data-tab=export]")
    with page.expect_download() as download:
        page.click("#export-csv")
    assert download.value.suggested_filename == "racelab-export-csv.zip"
    archive = zipfile.ZipFile(download.value.path())
    rows = list(csv.DictReader(io.StringIO(archive.read("trials.csv").decode())))
    assert [(int(r["id"]), r["participant_id"], r["outcome"]) for r in rows] == [(trial_id, "p01", outcome)]
    assert "data_dictionary.csv" in archive.namelist()
    report = page.text_content("#export-status")  # the page says what it wrote
    assert report.startswith("Exported racelab-export-csv.zip") and "trials 1," in report
    assert f"{len(archive.namelist())} files" in report
    with page.expect_download() as download:
        page.click("[data-file='ticks.csv']")
    with open(download.value.path(), encoding="utf-8") as handle:
        ticks = list(csv.DictReader(handle))
    assert len(ticks) > 0 and {t["trial_id"] for t in ticks} == {str(trial_id)}
    assert page.text_content("#export-status").startswith(
        "Exported ticks.csv ("
    ) and f"ticks {len(ticks)})" in (page.text_content("#export-status"))
    page.screenshot(path=artifact("dashboard-export.png"), full_page=True)

    # a lost link is replaced: the new token works, the old one no longer does
    page.click("#tabs [data-tab=participants]")
    page.once("dialog", lambda dialog: dialog.accept())
    page.click("[data-relink=p01]")
    page.wait_for_function(
        "old => (document.querySelector('#join-url') || {}).textContent !== old", arg=join_url
    )
    new_token = page.text_content("#join-url").split("token=", 1)[1]
    for participant_token, expected in ((token, 403), (new_token, 200)):
        me = httpx.get(f"{server.http}/api/me", headers={"Authorization": f"Bearer {participant_token}"})
        assert me.status_code == expected

    # and delete the participant's data, confirming with their id
    page.click("[data-delete=p01]")
    page.fill("[aria-label='confirm deleting p01']", "p01")
    page.click("#participants-table button.danger")
    page.wait_for_selector("#participants-table tr[data-participant=p01]", state="detached")
    assert sqlite3.connect(server.config.db).execute("select count(*) from trials").fetchone()[0] == 0
    assert page.errors == []


def test_the_experimenter_chooses_the_controllers_of_a_plan(page, live_server_factory):
    server = live_server_factory(settings_overrides=SHORT_TRIALS)
    log_in(page, server)
    boxes = page.locator("#participant-controllers input[name=controllers]")
    assert [boxes.nth(i).get_attribute("value") for i in range(boxes.count())] == [
        "conventional",
        "mixed",
        "safe",
    ]
    assert [boxes.nth(i).is_checked() for i in range(3)] == [True, True, False]  # the paper's two
    page.fill("#new-participant [name=id]", "p02")
    page.fill("#new-participant [name=trials_per_controller]", "2")
    page.check("#participant-controllers input[value=safe]")
    page.click("#new-participant button[type=submit]")
    row = page.locator("#participants-table tr[data-participant=p02]")
    row.wait_for()
    assert row.locator("[data-role=controllers]").text_content() == "conventional, mixed, safe"
    assert "0 / 8" in row.text_content()  # 2 practice + 2 x 3 measured
    page.screenshot(path=artifact("dashboard-plan-controllers.png"), full_page=True)
    assert [boxes.nth(i).is_checked() for i in range(3)] == [True, True, False]  # the form resets
    plan = httpx.get(
        f"{server.http}/api/participants/p02", headers={"Authorization": f"Bearer {server.token}"}
    ).json()["plan"]
    assert {t["controller"] for t in plan["trials"]} == {"conventional", "mixed", "safe"}
    for name in ("conventional", "mixed"):  # none chosen: the server's one-line error
        page.uncheck(f"#participant-controllers input[value={name}]")
    page.fill("#new-participant [name=id]", "p03")
    page.click("#new-participant button[type=submit]")
    page.wait_for_selector("#participant-error:has-text('controllers')")
    assert page.locator("#participants-table tr[data-participant=p03]").count() == 0
    assert page.errors == []


def test_a_simulated_study_from_the_page_lands_in_the_chart(page, live_server_factory):
    server = live_server_factory(settings_overrides=SHORT_TRIALS)
    log_in(page, server)
    page.click("#tabs [data-tab=studies]")
    for kind in ("level1", "level2"):
        page.uncheck(f"#new-study input[value={kind}]")
    page.fill("#new-study [name=trials]", "2")
    page.click("#new-study button[type=submit]")
    page.wait_for_selector("#study-job[data-status=finished]")
    assert "8 of 8 trials" in page.text_content("#study-progress")
    assert page.locator("#study-bar").evaluate("bar => bar.style.width") == "100%"
    page.wait_for_selector("#studies-table tr[data-study='1']")
    page.screenshot(path=artifact("dashboard-study.png"), full_page=True)
    page.click("#studies-table tr[data-study='1'] button")
    page.wait_for_selector("#tab-results:not([hidden])")
    page.wait_for_selector("[data-chart=blocking] svg rect[data-group=random][data-controller=mixed]")
    for kind in ("level0", "random"):
        for controller in ("conventional", "mixed"):
            for chart in ("blocking", "clean", "collision", "overtake"):
                bar = page.locator(
                    f"[data-chart={chart}] rect[data-group={kind}][data-controller={controller}]"
                )
                assert 0.0 <= float(bar.get_attribute("data-rate")) <= 1.0
    for metric in ("blocking", "clean"):
        row = page.locator(f"#comparisons-table tr[data-group=level0][data-metric={metric}]")
        assert row.locator("[data-role=p]").text_content() != "–"
    page.screenshot(path=artifact("dashboard-study-results.png"), full_page=True)
    assert page.errors == []


def test_the_experimenter_puts_simulated_chasers_into_a_plans_races(page, live_server_factory):
    server = live_server_factory()
    log_in(page, server)
    page.fill("#new-participant [name=id]", "m01")
    page.fill("#new-participant [name=race]", "human+level9")
    page.click("#new-participant button[type=submit]")
    page.wait_for_selector("#participant-error:has-text(\"unknown chaser 'level9'\")")
    assert page.locator("#participants-table tr[data-participant=m01]").count() == 0
    page.fill("#new-participant [name=race]", "human+level1")
    page.click("#new-participant button[type=submit]")
    row = page.locator("#participants-table tr[data-participant=m01]")
    row.wait_for()
    assert row.locator("[data-role=race]").text_content() == "human+level1"
    page.screenshot(path=artifact("dashboard-plan-race.png"), full_page=True)
    plan = httpx.get(
        f"{server.http}/api/participants/m01", headers={"Authorization": f"Bearer {server.token}"}
    ).json()["plan"]
    assert {t["race"] for t in plan["trials"]} == {"human+level1"}
    assert page.errors == []

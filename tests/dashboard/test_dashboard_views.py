"""The dashboard's views in Debian's chromium: login only, the live top view, result charts, the filters.

Screenshots of every view go to test-artifacts/ at 1280x720 and 1920x1080.
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import sqlite3
import threading
import time
from dataclasses import dataclass, field
from datetime import datetime
from pathlib import Path
from zoneinfo import ZoneInfo

import pytest
import websockets

from app.storage.study_sink import StudySink
from app.study.plans import make_plan
from controllers.config import Settings
from tests.support.browser import artifact
from tests.support.dashboard_page import log_in
from tests.support.driver import SHORT_TRIALS
from tests.support.live import LiveServer, give_consent, server_config

TIMEOUT_MS = 60_000
ZONE = "Europe/Berlin"
"""The browser's time zone in these tests (not the machine's, so that zones really show)."""
SIZES = {"small": (1280, 720), "large": (1920, 1080)}


def new_page(browser, size="small"):
    width, height = SIZES[size]
    context = browser.new_context(
        viewport={"width": width, "height": height}, timezone_id=ZONE, accept_downloads=True
    )
    page = context.new_page()
    page.set_default_timeout(TIMEOUT_MS)
    page.errors = []
    page.on("pageerror", lambda error: page.errors.append(str(error)))
    return page


class IdleParticipant:
    """A participant who starts one trial and never touches the pedals (their page sends released
    input, as a real one does); keeps the socket open until closed."""

    def __init__(self, url: str):
        self.url = url
        self.stop = threading.Event()
        self.error: BaseException | None = None
        self.thread = threading.Thread(target=lambda: asyncio.run(self._run()), daemon=True)

    async def _run(self) -> None:
        try:
            async with websockets.connect(self.url) as ws:
                await ws.recv()
                await ws.send(json.dumps({"type": "start"}))
                seq = 0
                while not self.stop.is_set():
                    with contextlib.suppress(TimeoutError):
                        await asyncio.wait_for(ws.recv(), timeout=0.05)
                    seq += 1
                    released = {"steering": 0.0, "throttle": 0.0, "brake": 0.0}
                    await ws.send(json.dumps({"type": "input", "seq": seq, "t_client": seq, **released}))
        except BaseException as error:  # reported by close()
            self.error = error

    def __enter__(self) -> IdleParticipant:
        self.thread.start()
        return self

    def __exit__(self, *exc) -> None:
        self.stop.set()
        self.thread.join(10)
        assert self.error is None, self.error


def test_nothing_but_the_login_shows_before_login(browser, live_server):
    page = new_page(browser)
    page.goto(f"{live_server.http}/dashboard")
    page.wait_for_selector("#login-form")
    visible = page.evaluate(
        """() => [...document.querySelectorAll('main > section, header nav, header button, #zone')]
            .filter((e) => e.offsetParent !== null || getComputedStyle(e).display !== 'none' && e.getClientRects().length)
            .map((e) => e.id || e.tagName)"""
    )
    assert visible == ["login"]
    assert "No participant is connected" not in page.inner_text("body")
    page.screenshot(path=artifact("dashboard-login.png"))
    page.fill("#token-input", "not-the-token")
    page.click("#login-form button")
    page.wait_for_selector("#login-error:has-text('not the experimenter token')")
    assert page.locator("#tabs").is_hidden() and page.locator("#tab-live").is_hidden()
    log_in(page, live_server)
    assert page.locator("#tabs").is_visible() and page.locator("#logout").is_visible()
    assert page.text_content("#zone").startswith(f"times in {ZONE} (CET)")
    page.click("#logout")
    page.wait_for_selector("#login:not([hidden])")
    assert page.locator("#tabs").is_hidden() and page.locator("#tab-participants").is_hidden()
    assert page.errors == []


def top_view_geometry(card) -> dict:
    """The card's top view measured in one go: the card is redrawn on every poll, so boxes taken one
    locator at a time can come from a detached drawing (a None box)."""
    return card.evaluate(
        """card => {
            const svg = card.querySelector("svg");
            const box = (el) => { const r = el.getBoundingClientRect(); return { x: r.x, y: r.y, width: r.width, height: r.height }; };
            const scale = svg.querySelector("[data-role=scale]");
            return {
                svg: box(svg),
                robots: { ego: box(svg.querySelector("rect[data-role=ego]")), opponent: box(svg.querySelector("rect[data-role=opponent]")) },
                bar_px: Number(scale.getAttribute("x2")) - Number(scale.getAttribute("x1")),
                bar_label: svg.querySelector("[data-role=scale-label]").textContent,
            };
        }"""
    )


def test_the_live_top_view_keeps_both_robots_in_sight_at_a_10_m_gap(browser, live_server_factory):
    # 40 s races: the ego is 10 m ahead of an idle participant after about 15 s
    server = live_server_factory(
        settings_overrides=["trial.duration_s=40"], public_url="http://lab-pc.example:8123"
    )
    with server.client() as http:
        made = http.post("/api/participants", json={"id": "p10", "practice": 0, "trials_per_controller": 1})
        token = give_consent(server.http, made.json()["token"])  # only a consenting participant races
        page = new_page(browser)
        log_in(page, server)
        # the join link of a participant made here is absolute, from --public-url, and kept on their row
        page.fill("#new-participant [name=id]", "p11")
        page.click("#new-participant button[type=submit]")
        link = page.text_content("#join-url")
        assert link.startswith("http://lab-pc.example:8123/join?token=")
        page.wait_for_selector("[data-link=p11]")
        assert page.text_content("[data-link=p11]") == link
        assert "CET" in page.text_content("#participants-table tr[data-participant=p11]")
        page.screenshot(path=artifact("dashboard-participants-public-url.png"), full_page=True)

        page.click("#tabs [data-tab=live]")
        card = page.locator("[data-session=p10]")
        with IdleParticipant(f"{server.ws}?token={token}"):
            gap = 0.0
            while gap < 10.0:  # the ego drives away from the idle participant
                sessions = http.get("/api/sessions").json()
                gap = sessions[0]["gap"] if sessions and sessions[0]["phase"] == "running" else 0.0
                time.sleep(0.01)
                assert not sessions or sessions[0]["phase"] in ("ready", "countdown", "running"), sessions
            http.post("/api/sessions/p10/pause")
            settled = None  # a step already under way when the pause came still lands: wait for it
            while settled != (now := http.get("/api/sessions").json()[0]):
                settled = now
                time.sleep(0.3)
            paused_gap = settled["gap"]
            assert paused_gap >= 10.0
            page.wait_for_selector("[data-session=p10].paused")
            page.wait_for_function(
                "gap => document.querySelector('[data-session=p10] [data-role=gap]').textContent === gap",
                arg=f"{paused_gap:.2f} m",
            )
            view = top_view_geometry(card)
            svg, robots = view["svg"], view["robots"]
            for box in robots.values():  # both squares inside the view, not at its edge
                assert svg["x"] < box["x"] and box["x"] + box["width"] < svg["x"] + svg["width"]
                assert svg["y"] < box["y"] and box["y"] + box["height"] < svg["y"] + svg["height"]
            distance = robots["ego"]["x"] - robots["opponent"]["x"]
            bar_m = float(view["bar_label"].split()[0])
            assert distance / (view["bar_px"] / bar_m) == pytest.approx(
                paused_gap, abs=0.3
            )  # the scale bar is right
            assert card.locator(".paused-banner").is_visible()
            assert (
                card.locator("[data-action=pause]").is_disabled()
                and card.locator("[data-action=resume]").is_enabled()
            )
            assert "this trial" in card.locator("[data-role=lateness]").text_content()
            page.screenshot(path=artifact("dashboard-live-paused-10m.png"), full_page=True)

            # a simulated study is not started under the racing participant without a word
            page.click("#tabs [data-tab=studies]")
            page.wait_for_selector("#study-racing:not([hidden])")
            page.click("#new-study button[type=submit]")
            page.wait_for_selector("#study-warning:not([hidden])")
            assert "racing now (p10)" in page.text_content("#study-warning")
            page.screenshot(path=artifact("dashboard-study-warning.png"), full_page=True)
            assert http.get("/api/studies/jobs").json() == []
            page.click("#study-warning button.secondary")

            # resumed, the card looks running again; once the trial ends it shows the next one and the outcome
            page.click("#tabs [data-tab=live]")
            card.locator("[data-action=resume]").click()
            page.wait_for_selector("[data-session=p10][data-paused='0']:not(.paused)")
            assert card.locator("[data-action=pause]").is_enabled()
            page.wait_for_selector("[data-session=p10][data-phase=ready] [data-role=next]")
            trial = sqlite3.connect(server.config.db).execute("select outcome, time_s from trials").fetchone()
            assert card.locator("[data-role=next]").text_content().startswith("trial 2 of 2 (measured)")
            assert f"{trial[0]} at {trial[1]:.1f} s" in card.locator("[data-role=last]").text_content()
            assert card.locator("[data-role=time]").count() == 0  # no stale race figures
            assert "last trial" in card.locator("[data-role=lateness]").text_content()
            page.screenshot(path=artifact("dashboard-live-between-trials.png"), full_page=True)
    assert page.errors == []


@dataclass
class ThreeControllerPlan:
    """A study plan as StudySink reads it, with the third controller a StudyPlan does not know yet."""

    opponents: tuple = ("level0",)
    controllers: tuple = ("conventional", "mixed", "safe")
    trials: int = 12
    seed: int = 0
    settings: Settings = field(default_factory=lambda: Settings().with_overrides(SHORT_TRIALS))

    def tasks(self):
        return [
            (o, c, self.seed + i)
            for o in self.opponents
            for c in self.controllers
            for i in range(self.trials)
        ]


OUTCOMES = {
    # both block every trial (the paper's count); conventional collides in 9 of 12, mixed never
    "conventional": ["collision"] * 9 + ["blocked"] * 3,
    "mixed": ["blocked"] * 12,
    "safe": ["overtaken"] + ["blocked"] * 11,
}


@pytest.fixture(scope="module")
def study_server(tmp_path_factory):
    """A server whose database holds study 1: level 0 against three controllers, outcomes as OUTCOMES."""
    config = server_config(tmp_path_factory.mktemp("study"), settings_overrides=SHORT_TRIALS)
    with LiveServer(config) as server:
        with StudySink(config.db, ThreeControllerPlan(), code_version="test") as sink:
            for controller, outcomes in OUTCOMES.items():
                for seed, outcome in enumerate(outcomes):
                    sink.add(
                        {"seed": seed, "outcome": outcome, "time_s": 20.0, "final_gap": 1.0}
                        | {"opponent": "level0", "controller": controller}
                    )
        store = server.state.store
        for number in range(PEOPLE):  # many participants with long ids: the charts must wrap, not overlap
            person = f"participant-with-a-long-id-{number:02d}"
            plan = make_plan(number, practice=0, trials_per_controller=1, seed=number)
            store.create_participant(person, plan=plan)
            for item in plan["trials"]:
                trial_id = store.start_trial(
                    participant_id=person,
                    plan_index=item["index"],
                    practice=False,
                    controller=item["controller"],
                    opponent_kind="human",
                    seed=item["seed"],
                    settings=server.state.sessions.settings.to_dict(),
                    code_version="test",
                    input_source="browser",
                )
                outcome = "collision" if item["controller"] == "conventional" and number % 2 else "blocked"
                store.finish_trial(
                    trial_id,
                    outcome=outcome,
                    time_s=20.0,
                    final_gap=1.0,
                    lateness=None,
                    input_health=None,
                    mpc=None,
                )
        store.flush()
        yield server


PEOPLE = 14
"""Human participants in the study server's database, each with a conventional and a mixed trial."""


def overlapping(boxes: list[dict]) -> list[tuple[int, int]]:
    def meet(a, b):
        return (
            a["x"] < b["x"] + b["width"]
            and b["x"] < a["x"] + a["width"]
            and a["y"] < b["y"] + b["height"]
            and (b["y"] < a["y"] + a["height"])
        )

    return [(i, j) for i in range(len(boxes)) for j in range(i + 1, len(boxes)) if meet(boxes[i], boxes[j])]


@pytest.mark.parametrize("size", ["small", "large"])
def test_result_charts_show_controllers_that_differ_only_in_collisions(browser, study_server, size):
    page = new_page(browser, size)
    log_in(page, study_server)
    page.click("#tabs [data-tab=results]")
    clean = page.locator("#results-charts [data-chart=clean] svg")
    clean.wait_for()

    def rate(chart: str, controller: str) -> float:
        bar = page.locator(f"[data-chart={chart}] rect[data-group=level0][data-controller={controller}]")
        return float(bar.get_attribute("data-rate"))

    assert rate("blocking", "conventional") == rate("blocking", "mixed") == 1.0
    assert rate("clean", "conventional") == pytest.approx(3 / 12) and rate("clean", "mixed") == 1.0
    assert rate("collision", "conventional") == pytest.approx(9 / 12) and rate("collision", "mixed") == 0.0
    assert rate("overtake", "safe") == pytest.approx(1 / 12)
    # the clean rate's paired test: 9 pairs where only mixed blocked cleanly, 0 the other way: 2 / 2^9
    p_clean = page.locator("[data-chart=clean] text[data-group=level0][data-test=conventional-mixed]")
    assert float(p_clean.get_attribute("data-p")) == pytest.approx(2 / 2**9)
    assert p_clean.text_content().startswith("conv–mixed p 0.0039")  # then its tooltip
    assert (
        float(
            page.locator(
                "[data-chart=blocking] text[data-group=level0][data-test=conventional-mixed]"
            ).get_attribute("data-p")
        )
        == 1.0
    )
    row = page.locator(
        "#comparisons-table tr[data-group=level0][data-metric=clean][data-pair=conventional-mixed]"
    )
    assert row.locator("[data-role=p]").text_content() == "0.0039"
    assert "McNemar" in row.text_content() and "9" in row.text_content()
    # charts fill the page; every % label stands clear of the others; axes have titles; the paper's rate shows
    page_width = page.evaluate("document.documentElement.clientWidth")
    rows: dict[float, float] = {}  # the charts of a row together span the page (one or two a row)
    for chart in ("blocking", "clean", "collision", "overtake"):
        box = page.locator(f"[data-chart={chart}] svg").bounding_box()
        rows[round(box["y"])] = rows.get(round(box["y"]), 0.0) + box["width"]
    assert len(rows) in (2, 4) and all(width > 0.9 * page_width - 60 for width in rows.values()), rows
    # every group is drawn: level 0, the humans pooled, each participant
    assert page.locator("[data-chart=clean] [data-role=group]").count() == 2 + PEOPLE
    bars = 3 + 2 * (1 + PEOPLE)  # level 0: three controllers; the humans pooled and each: two
    for chart in ("blocking", "clean", "collision", "overtake"):
        svg = page.locator(f"[data-chart={chart}] svg")
        labels = [label.bounding_box() for label in svg.locator("[data-role=label], [data-role=group]").all()]
        assert len(labels) == bars + 2 + PEOPLE and overlapping(labels) == []
        assert "%" in svg.locator("[data-role=label]").first.text_content()
    assert "trials blocked [%]" in page.text_content("[data-chart=blocking] svg")
    assert page.locator("[data-chart=blocking] svg path[fill='#fff']").count() >= 2  # the paper's 100 % (◇)
    page.screenshot(path=artifact(f"dashboard-results-{size}.png"), full_page=True)

    if size == "small":  # each chart downloads as SVG and as PNG
        with page.expect_download() as svg_file:
            page.click("[data-download='clean.svg']")
        text = Path(svg_file.value.path()).read_text(encoding="utf-8")
        assert svg_file.value.suggested_filename == "racelab-clean-rate.svg"
        assert text.startswith("<?xml") and 'data-controller="mixed"' in text and "var(--" not in text
        with page.expect_download() as png_file:
            page.click("[data-download='clean.png']")
        data = Path(png_file.value.path()).read_bytes()
        assert data[:8] == b"\x89PNG\r\n\x1a\n"
        width = int.from_bytes(data[16:20], "big")
        assert width == 2 * int(float(page.locator("[data-chart=clean] svg").get_attribute("width")))
    assert page.errors == []


def test_the_paired_plot_draws_each_participant_and_the_means(browser, study_server):
    # clean rate: the 7 odd participants collide with conventional (0 -> 1), the 7 even ones block with both (1 -> 1)
    page = new_page(browser)
    log_in(page, study_server)
    page.click("#tabs [data-tab=results]")
    chart = page.locator("#participant-analysis [data-paired=clean-conventional-mixed] svg")
    chart.wait_for()
    lines = chart.locator("[data-role=participant]")
    assert lines.count() == PEOPLE
    moves = sorted(
        (float(g.get_attribute("data-first")), float(g.get_attribute("data-second"))) for g in lines.all()
    )
    assert moves == [(0.0, 1.0)] * (PEOPLE // 2) + [(1.0, 1.0)] * (PEOPLE // 2)
    assert chart.locator("[data-role=shared]").all_text_contents() == [
        "×7",
        "×7",
    ]  # lines drawn over each other
    means = [float(m.get_attribute("data-mean")) for m in chart.locator("[data-role=mean-point]").all()]
    assert means == [0.5, 1.0]
    assert chart.locator("[data-role=mean-ci]").count() == 2
    row = page.locator("#participant-analysis-table tr[data-metric=clean][data-pair=conventional-mixed]")
    # 7 non-zero differences, all +1: 2 / 2^7 for both tests; every mixed trial blocks cleanly: no finite odds ratio
    assert row.locator("[data-method=wilcoxon_signed_rank]").text_content() == "0.016"
    assert row.locator("[data-method=sign_test]").text_content() == "0.016"
    assert row.locator("[data-method=gee_logistic]").text_content() == "not estimable"
    assert "infinite" in row.locator("[data-method=gee_logistic]").get_attribute("title")
    assert "Left out of every result: " in page.text_content("#participant-analysis")
    page.locator("#participant-analysis").screenshot(path=artifact("dashboard-results-by-participant.png"))
    assert page.errors == []


def test_trial_filters(browser, study_server):
    page = new_page(browser, "large")
    log_in(page, study_server)
    page.click("#tabs [data-tab=trials]")
    page.wait_for_selector("#trials-table tbody tr")
    db = sqlite3.connect(study_server.config.db)

    def shown() -> list[int]:
        return [int(r.get_attribute("data-trial")) for r in page.locator("#trials-table tbody tr").all()]

    def choose(name: str, value: str, expected_sql: str, params=()) -> None:
        page.select_option(f"#trials-filters [name={name}]", value)
        expected = [
            r[0] for r in db.execute(f"select id from trials where {expected_sql} order by id desc", params)
        ]
        page.wait_for_function(
            "n => document.querySelector('#trials-more').dataset.total === String(n)", arg=len(expected)
        )
        assert shown() == expected

    everything = db.execute("select count(*) from trials").fetchone()[0]
    assert len(shown()) == everything == 36 + 2 * PEOPLE
    date = page.locator("#trials-table tbody tr [data-role=date]").first.text_content()
    assert date.endswith("CET") or date.endswith("CEST")
    choose("controller", "conventional", "controller = 'conventional'")
    choose("outcome", "collision", "controller = 'conventional' and outcome = 'collision'")
    assert len(shown()) == 9 + PEOPLE // 2
    page.screenshot(path=artifact("dashboard-trials-filtered.png"), full_page=True)
    choose("outcome", "", "controller = 'conventional'")
    choose("controller", "", "1")
    choose("opponent", "level0", "opponent_kind = 'level0'")
    choose("study_id", "1", "study_id = 1")
    choose("participant_id", "sim", "participant_id = 'sim' and study_id = 1")
    choose("outcome", "overtaken", "participant_id = 'sim' and outcome = 'overtaken'")
    assert len(shown()) == 1
    # dates are the experimenter's local days
    today = datetime.now(ZoneInfo(ZONE)).date()
    page.fill("#trials-filters [name=date_from]", today.replace(year=today.year + 1).isoformat())
    page.dispatch_event("#trials-filters [name=date_from]", "change")
    page.wait_for_function("() => document.querySelector('#trials-more').dataset.total === '0'")
    page.fill("#trials-filters [name=date_from]", today.isoformat())
    page.fill("#trials-filters [name=date_to]", today.isoformat())
    page.dispatch_event("#trials-filters [name=date_to]", "change")
    page.wait_for_function(
        "() => document.querySelector('#trials-more').dataset.total === '1'"
    )  # sim, overtaken
    page.click("#trials-filters button[type=reset]")
    page.wait_for_function(
        "n => document.querySelector('#trials-more').dataset.total === String(n)", arg=everything
    )
    # every tab at 1920 x 1080, kept for a look
    ready = {"participants": " #participants-table tbody tr", "results": " [data-chart=overtake] svg"}
    for tab in ("participants", "live", "results", "trials", "studies", "export"):
        page.click(f"#tabs [data-tab={tab}]")
        page.wait_for_selector(f"#tab-{tab}:not([hidden]){ready.get(tab, '')}")
        page.screenshot(path=artifact(f"dashboard-{tab}-1920.png"))
    assert page.errors == []

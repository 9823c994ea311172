"""The dashboard's participant form designs a plan (order, counterbalancing, pilot), the table shows
each plan's realised order, and a protocol file replaces the form's plan fields (chromium)."""

from __future__ import annotations

import httpx
import pytest

from tests.support.browser import artifact
from tests.support.dashboard_page import dashboard_page, log_in
from tests.support.driver import SHORT_TRIALS

PROTOCOL = """
name: Blocked study
controllers: [mixed, safe, conventional]
order: blocked
trials_per_controller: 2
practice: 1
self_registration: {enabled: true, study_code: lab-study, cap: 12}
"""


@pytest.fixture
def page(browser):
    with dashboard_page(browser) as page:
        yield page


def plan_of(server, pid: str) -> dict:
    headers = {"Authorization": f"Bearer {server.token}"}
    return httpx.get(f"{server.http}/api/participants/{pid}", headers=headers).json()


def test_the_form_makes_a_blocked_williams_plan_for_a_pilot(page, live_server_factory):
    server = live_server_factory(settings_overrides=SHORT_TRIALS)
    log_in(page, server)
    assert page.is_hidden("#protocol-plan")
    page.fill("#new-participant [name=id]", "pilot01")
    page.select_option("#new-participant [name=order]", "blocked")
    page.fill("#new-participant [name=blocks_per_controller]", "2")
    page.select_option("#new-participant [name=counterbalancing]", "williams")
    page.fill("#new-participant [name=practice]", "1")
    page.fill("#new-participant [name=trials_per_controller]", "2")
    page.check("#new-participant [name=pilot]")
    page.click("#new-participant button[type=submit]")
    row = page.locator("#participants-table tr[data-participant=pilot01]")
    row.wait_for()
    # participant 0, row A B of the design, repeated for the second pass
    assert row.locator("[data-role=order]").text_content() == (
        "blocked, williams: conventional | mixed | conventional | mixed"
    )
    assert row.locator("[data-role=pilot]").text_content() == "pilot"
    page.screenshot(path=artifact("dashboard-participants-order.png"), full_page=True)
    person = plan_of(server, "pilot01")
    assert person["pilot"] is True
    items = person["plan"]["trials"]
    assert [(t["controller"][0], t["practice"], t["block"]) for t in items] == [
        ("c", True, 0), ("c", False, 0),
        ("m", True, 1), ("m", False, 1),
        ("c", True, 2), ("c", False, 2),
        ("m", True, 3), ("m", False, 3),
    ]  # fmt: skip
    page.fill("#new-participant [name=id]", "p02")  # a blocked order that does not split evenly
    page.select_option("#new-participant [name=order]", "blocked")
    page.fill("#new-participant [name=blocks_per_controller]", "3")
    page.click("#new-participant button[type=submit]")
    page.wait_for_selector("#participant-error:has-text('must split into')")
    assert page.errors == []


def test_a_protocol_file_decides_the_plans_and_the_form_says_so(page, live_server_factory, tmp_path):
    path = tmp_path / "study.yaml"
    path.write_text(PROTOCOL, encoding="utf-8")
    server = live_server_factory(settings_overrides=SHORT_TRIALS, protocol=path)
    log_in(page, server)
    note = page.locator("#protocol-plan")
    note.wait_for()
    text = note.text_content()
    assert text.startswith('Plans follow protocol "Blocked study" v1 (SHA-256 ')
    assert "not frozen yet" in text and "blocked, williams, mixed, safe, conventional" in text
    assert f"{server.http}/join/lab-study?pid=ID (at most 12)" in text
    assert page.is_hidden("#new-participant [name=practice]")
    assert page.is_hidden("#participant-controllers")
    for n in range(2):
        page.fill("#new-participant [name=id]", f"s{n}")
        page.click("#new-participant button[type=submit]")
        page.locator(f"#participants-table tr[data-participant=s{n}]").wait_for()
    orders = [page.locator(f"tr[data-participant=s{n}] [data-role=order]").text_content() for n in range(2)]
    # Williams rows 0 and 1 of three controllers: m s c and s c m
    assert orders == [
        "blocked, williams: mixed | safe | conventional (protocol v1)",
        "blocked, williams: safe | conventional | mixed (protocol v1)",
    ]
    page.screenshot(path=artifact("dashboard-participants-protocol.png"), full_page=True)
    assert plan_of(server, "s1")["plan"]["protocol_version"] == 1
    page.click("#tabs [data-tab=results]")  # the primary test, named before any data has it
    summary = page.locator("#results-summary")
    summary.filter(has_text="Primary outcome of protocol v1").wait_for()
    assert (
        "blocking rate, mixed vs safe, wilcoxon_signed_rank: not estimable yet (alpha 0.05)"
        in summary.text_content()
    )
    page.check("#results-pilots")
    summary.filter(has_text="pilots included").wait_for()
    assert page.errors == []

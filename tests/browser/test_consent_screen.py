"""The consent screen and what follows it, in chromium: declining asks again (by mouse and by
keyboard), the participant's copy (printed and downloaded), the device's name during the race,
Viser's own connection pill kept out of the participant's view, and a bad join link's page."""

from __future__ import annotations

import hashlib
import re
from html import unescape
from pathlib import Path

from app.server.consent import TEMPLATE
from tests.browser.test_race_view import ready_with_view
from tests.server.test_participant_api import GAMEPAD
from tests.support.browser import artifact
from tests.support.join_page import (
    G29_CHROME_ID,
    agree,
    create_participant,
    next_frames,
    open_page,
    participant_row,
    set_pad,
    wait_for,
)

PRINT_SPY = """window.print = function () {
  const top = window.top;
  top.__printed = (top.__printed || []).concat([document.title]);
};"""
"""Stands in for the browser's print dialog (headless chromium has none): records what was printed."""


def field(html: str, name: str) -> str:
    match = re.search(rf'data-field="{name}">([^<]*)<', html)
    assert match, name
    return unescape(match.group(1))


def test_declining_takes_a_second_step_that_escape_or_go_back_cancels(browser, live_server):
    made = create_participant(live_server, "dec01", practice=0, trials_per_controller=1)
    page = open_page(browser, live_server.http + made["join_url"], fake_gamepad=False)
    page.wait_for_selector("#screen-consent:not([hidden])")
    page.screenshot(path=str(artifact("consent_text.png")))
    page.click("#consent-decline")
    assert page.is_visible("#consent-decline-confirm") and page.is_hidden("#consent-actions")
    assert page.evaluate("() => document.activeElement.id") == "consent-decline-back"  # the safe choice
    page.locator("#consent-decline-confirm").screenshot(path=str(artifact("consent_decline_confirm.png")))
    page.screenshot(path=str(artifact("consent_decline_confirm_page.png")))
    page.keyboard.press("Escape")
    assert page.is_hidden("#consent-decline-confirm") and page.is_visible("#consent-agree")
    page.click("#consent-decline")
    page.click("#consent-decline-back")
    assert page.is_hidden("#consent-decline-confirm")
    assert participant_row(live_server, "dec01")["consent"] is None  # nothing stored by asking

    # by keyboard alone: Enter on "I do not want to take part", then on "Yes"
    page.focus("#consent-decline")
    page.keyboard.press("Enter")
    assert page.evaluate("() => document.activeElement.id") == "consent-decline-back"
    page.keyboard.press("Shift+Tab")
    assert page.evaluate("() => document.activeElement.id") == "consent-decline-yes"
    page.keyboard.press("Enter")
    page.wait_for_selector("#screen-declined:not([hidden])")
    stored = participant_row(live_server, "dec01")
    assert stored["status"] == "declined" and stored["consent"]["given"] is False
    assert page.is_hidden("#consent-copy")  # no copy of a consent not given
    assert page.errors == []


def test_agreeing_is_one_click_and_offers_a_printable_and_a_downloadable_copy(browser, live_server):
    made = create_participant(live_server, "copy11", practice=0, trials_per_controller=1)
    context = browser.new_context(viewport={"width": 1280, "height": 800}, accept_downloads=True)
    context.add_init_script(PRINT_SPY)
    page = context.new_page()
    page.errors = []
    page.on("pageerror", lambda error: page.errors.append(str(error)))
    page.goto(live_server.http + made["join_url"])
    agree(page)  # one click: no question
    stored = participant_row(live_server, "copy11")["consent"]
    assert stored["given"] is True
    assert page.is_visible("#consent-copy")
    page.screenshot(path=str(artifact("consent_copy_offered.png")))
    agreed_hash = hashlib.sha256(TEMPLATE.read_bytes()).hexdigest()  # computed here, from the file

    with page.expect_download() as saved:
        page.click("#consent-copy-download")
    assert saved.value.suggested_filename == "consent-copy11.html"
    copy = Path(saved.value.path()).read_text(encoding="utf-8")
    assert field(copy, "text_sha256") == agreed_hash == stored["text_sha256"]
    assert field(copy, "participant") == "copy11" and field(copy, "agreed_at") == stored["at"]
    assert "<h2>Your rights</h2>" in copy and "<h2>Who can take part</h2>" in copy

    page.click("#consent-copy-print")
    wait_for(lambda: page.evaluate("() => window.__printed"), what="the copy to be printed", page=page)
    assert page.evaluate("() => window.__printed") == ["Your consent: copy11"]
    printed = page.frame_locator("#consent-copy-frame")
    assert printed.locator("[data-field=text_sha256]").text_content() == agreed_hash

    # the saved file as it prints (its print styles)
    sheet = context.new_page()
    sheet.set_content(copy)
    sheet.emulate_media(media="print")
    sheet.screenshot(path=str(artifact("consent_copy_print.png")), full_page=True)
    sheet.emulate_media(media="screen")
    sheet.screenshot(path=str(artifact("consent_copy_screen.png")))

    page.reload()  # offered again later
    page.wait_for_selector("#screen-check:not([hidden])")
    assert page.is_visible("#consent-copy")
    for key in ("ArrowLeft", "ArrowRight", "ArrowUp", "ArrowDown"):
        page.keyboard.press(key)
    page.click("#check-keyboard-continue")
    page.wait_for_selector("#screen-race:not([hidden])")
    assert page.is_hidden("#consent-copy")  # not over the race
    assert page.errors == []
    context.close()


def test_the_race_names_the_wheel_by_its_profile_not_its_raw_id(browser, live_server):
    made = create_participant(live_server, "name01", practice=0, trials_per_controller=1)
    page = open_page(browser, live_server.http + made["join_url"])
    agree(page)
    page.evaluate(
        "([c]) => fetch('/api/me/calibration', {method: 'PUT', headers: {'Content-Type': 'application/json', Authorization: 'Bearer ' + sessionStorage.getItem('racelab-page-credential')}, body: JSON.stringify(c)})",
        [GAMEPAD],
    )
    page.reload()
    page.wait_for_selector("#screen-check:not([hidden])")
    page.evaluate("([id]) => window.__fakePad.plug(id, '', [0.1, 1, 1, 1, 0, 0], 16)", [G29_CHROME_ID])
    next_frames(page)
    for axes in ({0: -0.9}, {0: 0.7}, {0: 0.1}, {2: -0.8}, {2: 1.0}, {3: -0.6}, {3: 1.0}):
        set_pad(page, axes=axes)
    page.click("#check-pad-continue")
    page.wait_for_selector("#screen-calibrate:not([hidden])")
    page.click("#calibrate-saved")
    page.wait_for_selector("#screen-race:not([hidden])")
    wait_for(
        lambda: page.text_content("#hud-device") == "Driving with Logitech G29.", what="the wheel's name"
    )
    page.screenshot(path=str(artifact("race_device_name.png")))
    assert "Vendor" not in page.inner_text("#screen-race") and "046d" not in page.inner_text("#screen-race")
    page.evaluate("() => window.__fakePad.unplug()")
    wait_for(lambda: "not connected" in page.text_content("#hud-device"), what="the unplugged message")
    assert page.text_content("#hud-device") == "Logitech G29 is not connected: press a pedal to wake it."

    # other devices: the name in their id, else "your wheel" / "your gamepad", never vendor numbers
    names = page.evaluate(
        """async () => {
      const { deviceName } = await import('/static/js/profiles.js');
      const env = { browser: 'chrome', os: 'linux' };
      return [
        deviceName({ id: 'Thrustmaster T150 Racing Wheel (Vendor: 044f Product: b677)', mapping: '' }, env),
        deviceName({ id: 'Vendor: 046d Product: c24f', mapping: '' }, { browser: 'firefox', os: 'mac' }),
        deviceName({ id: '(Vendor: 1234 Product: 5678)', mapping: '' }, env),
        deviceName({ id: '1234-5678-', mapping: 'standard' }, env),
      ];
    }"""
    )
    assert names == ["Thrustmaster T150 Racing Wheel", "Logitech G29", "your wheel", "your gamepad"]


def test_visers_connection_pill_is_not_in_the_participants_view(browser, live_server_factory):
    server = live_server_factory(viser=True)
    page, frame, _ = ready_with_view(browser, server, "pill01")
    pill = frame.get_by_text("Connected", exact=True)
    pill.wait_for(state="attached")
    view = page.locator(".view").bounding_box()
    box = pill.bounding_box()
    assert box is not None and box["y"] + box["height"] <= view["y"], (box, view)  # above the clip
    frame_box = page.locator("#viser").bounding_box()
    assert (
        frame_box["width"] == view["width"]
        and frame_box["y"] + frame_box["height"] == view["y"] + view["height"]
    )
    page.screenshot(path=str(artifact("race_ready_no_pill.png")))


def test_a_bad_join_link_shows_a_page_in_the_house_style(browser, live_server):
    page = open_page(browser, f"{live_server.http}/join?token=retired-or-mistyped", fake_gamepad=False)
    assert page.text_content("h1") == "This join link is not valid"
    assert "ask the experimenter for your join link again" in " ".join(page.inner_text("body").split())
    card = page.locator(".screen.card")
    assert card.evaluate("e => getComputedStyle(e).backgroundColor") == "rgb(255, 255, 255)"
    assert page.evaluate("() => getComputedStyle(document.body).backgroundColor") == "rgb(238, 240, 243)"
    page.screenshot(path=str(artifact("join_bad_link.png")))
    page.goto(f"{live_server.http}/join?token=%3Cscript%3E")
    assert page.text_content("h1") == "This join link is damaged"
    page.screenshot(path=str(artifact("join_damaged_link.png")))
    assert [e for e in page.errors if "Failed to load resource" not in e] == []  # only the 403 and 400

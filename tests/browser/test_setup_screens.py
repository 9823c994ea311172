"""The participant's steps before the race in a real chromium: consent text and hash, the input
check for the keyboard and a wheel, the calibration, the experimenter-details switch.

Each step is also kept as a screenshot in test-artifacts/ at 1280x720 and 1920x1080.
"""

from __future__ import annotations

import hashlib

from app.server.consent import load_consent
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

SIZES = ((1280, 720), (1920, 1080))

CONSENT_MD = """# Steering study at the Example Lab

**Who runs it:** Dr. Ada Example, Example Lab. Approval number **EC-2026-042**.

Only-in-this-file sentence: you may stop at any time.

<script>window.__pwned = "script"</script>
<img src="x" onerror="window.__pwned = 'img'">
[a javascript link](javascript:window.__pwned='link') and [our site](https://example.org/study)
"""


def shoot(page, name: str, *, show: str | None = None) -> None:
    """Screenshots of what the participant sees now, at both window sizes (scrolled to ``show``)."""
    for width, height in SIZES:
        page.set_viewport_size({"width": width, "height": height})
        next_frames(page, 2)
        if show:
            page.locator(show).first.scroll_into_view_if_needed()
        page.screenshot(path=str(artifact(f"setup_{name}_{width}x{height}.png")))
    page.set_viewport_size({"width": 1280, "height": 800})


def visible_text(page) -> str:
    return page.inner_text("body").lower()


def test_the_consent_text_comes_from_the_given_file_safely_and_its_hash_is_stored(
    browser, live_server_factory, tmp_path
):
    path = tmp_path / "our_consent.md"
    path.write_text(CONSENT_MD, encoding="utf-8")
    server = live_server_factory(consent=path)
    made = create_participant(server, "form01", practice=1, trials_per_controller=1)
    page = open_page(browser, server.http + made["join_url"])
    page.wait_for_selector("#screen-consent:not([hidden])")
    text = page.inner_text("#consent-text")
    assert "Only-in-this-file sentence" in text and "EC-2026-042" in text
    assert page.inner_text("#consent-text h1") == "Steering study at the Example Lab"
    assert "1 practice race and 2 measured races" in page.inner_text("#consent-plan")
    # the file's raw HTML is shown as text, never run; the javascript: link is no link
    assert "<script>" in text
    assert page.query_selector_all("#consent-text script, #consent-text img") == []
    hrefs = page.eval_on_selector_all("#consent-text a", "links => links.map((a) => a.getAttribute('href'))")
    assert hrefs == ["https://example.org/study"]
    page.click("text=a javascript link")
    assert page.evaluate("() => window.__pwned") is None

    # the text changes under the page (as after a restart with another file): the answer is refused
    second = tmp_path / "second.html"
    second.write_text("<h1>Second text</h1><p onclick='window.__pwned=1'>New terms.</p>", encoding="utf-8")
    server.state.consent = load_consent(second)
    page.click("#consent-agree")
    wait_for(lambda: "changed" in page.inner_text("#banner"), what="the changed-text banner")
    assert participant_row(server, "form01")["consent"] is None
    assert page.inner_text("#consent-text h1") == "Second text"
    assert page.get_attribute("#consent-text p", "onclick") is None
    agree(page)
    stored = participant_row(server, "form01")["consent"]
    assert stored["given"] is True and stored["form"] == "second.html"
    assert stored["text_sha256"] == hashlib.sha256(second.read_bytes()).hexdigest()
    assert page.errors == [
        "console: Failed to load resource: the server responded with a status of 409 (Conflict)"
    ]


def test_the_keyboard_path_never_mentions_pedals(browser, live_server):
    made = create_participant(live_server, "keys02", practice=0, trials_per_controller=1)
    page = open_page(browser, live_server.http + made["join_url"], fake_gamepad=False)
    page.wait_for_selector("#screen-consent:not([hidden])")
    assert "Ethics approval" in page.inner_text("#consent-text")  # the shipped template
    assert page.is_visible("#consent-scroll")  # the template is longer than its box
    shoot(page, "1_consent")
    page.eval_on_selector("#consent-text", "(text) => { text.scrollTop = text.scrollHeight; }")
    page.wait_for_selector("#consent-scroll", state="hidden")
    shoot(page, "1_consent_end")
    agree(page)
    assert "pedal" not in visible_text(page)
    shoot(page, "2_check_keyboard_start")
    for key in ("ArrowLeft", "KeyD", "ArrowUp"):
        page.keyboard.press(key)
    page.keyboard.down("ArrowDown")
    next_frames(page)
    assert page.get_attribute("#check-keys-picture [data-key=brake]", "class") == "key on done"
    assert page.is_disabled("#check-keyboard-continue") is False
    assert "pedal" not in visible_text(page)
    shoot(page, "3_check_keyboard_done")
    page.keyboard.up("ArrowDown")
    page.click("#check-keyboard-continue")
    page.wait_for_selector("#screen-race:not([hidden])")
    next_frames(page)
    assert "pedal" not in visible_text(page)
    assert participant_row(live_server, "keys02")["calibration"]["device"] == "keyboard"
    assert page.errors == []


def test_a_wheel_check_and_calibration_with_details_and_a_wake_message_that_clears(browser, live_server):
    made = create_participant(live_server, "wheel02", practice=0, trials_per_controller=1)
    page = open_page(browser, live_server.http + made["join_url"])
    agree(page)
    page.evaluate("([id]) => window.__fakePad.plug(id, '', [0, 1, 1, 1, 0, 0], 16)", [G29_CHROME_ID])
    next_frames(page)
    assert page.inner_text("#check-pads h2") == "Logitech G29 Driving Force Racing Wheel"
    assert page.is_hidden(".raw-axes") and page.is_hidden(".buttons")
    assert "mapping" not in visible_text(page) and "axis" not in visible_text(page)
    set_pad(page, axes={0: -0.8})  # turning: the pictured wheel turns too
    set_pad(page, axes={0: 0.8, 2: -1.0})
    shoot(page, "4_check_wheel")

    # the switch shows the raw views and hides them again
    page.check("#details-toggle")
    next_frames(page)
    assert page.is_visible(".raw-axes") and page.is_visible(".buttons")
    assert 'mapping ""' in page.inner_text("#check-pads") and "g29_chrome_linux" in page.inner_text(
        "#check-pads"
    )
    assert page.inner_text(".raw-axes").count("axis") == 6
    shoot(page, "5_check_wheel_details", show=".pad .details")
    page.uncheck("#details-toggle")
    assert page.is_hidden(".raw-axes") and "mapping" not in visible_text(page)

    # the wheel sleeps: the page says so, and stops saying so when it is back
    page.evaluate("() => window.__fakePad.unplug()")
    next_frames(page)
    assert "press a pedal to wake it" in page.inner_text("#check-lost")
    page.evaluate("() => window.__fakePad.plug(window.__fakePad.state.id, '', [0, 1, 1, 1, 0, 0], 16)")
    next_frames(page)
    assert page.is_hidden("#check-lost") and "wake" not in visible_text(page)
    for axes in ({0: -0.8}, {0: 0.8}, {0: 0.0}, {2: -1.0}, {2: 1.0}, {3: -1.0}, {3: 1.0}):
        set_pad(page, axes=axes)
    page.click("#check-pad-continue")

    # calibration: one picture and plain words per step; the raw findings only in the details
    page.wait_for_selector("#screen-calibrate:not([hidden])")
    assert page.is_hidden("#calibrate-dead-zone") and page.is_hidden("#calibrate-raw")
    poses = ({}, {0: -1.0}, {0: 1.0}, {0: 0.0, 2: -1.0}, {2: 1.0, 3: -1.0})
    for step, axes in enumerate(poses, start=1):
        assert page.inner_text("#calibrate-ask").startswith(f"Step {step} of 5")
        assert "axis" not in visible_text(page)
        if step == 2:
            page.click("#calibrate-record")  # the wheel did not move yet: a plain retry message
            assert "did not seem to move" in page.inner_text("#calibrate-message")
        set_pad(page, axes=axes)
        shoot(page, f"6_calibrate_step{step}")
        page.click("#calibrate-record")
        assert page.inner_text("#calibrate-message").startswith("Got it: ")
    set_pad(page, axes={3: 1.0, 0: -0.5})  # half left, less the G29 profile's dead zone of 0.01
    steering = (0.5 - 0.01) / (1 - 0.01)
    assert page.inner_text("#calibrate-steer") == f"Steering: {round(100 * steering)}% left"
    wheel = page.get_attribute("#calibrate-picture .wheel", "style")
    assert f"rotate({-90 * steering:.1f}deg)" in wheel  # a left turn: the pictured wheel turns anticlockwise
    shoot(page, "7_calibrate_done")

    # asleep during the calibration, then back: the message goes away on its own
    page.evaluate("() => window.__fakePad.unplug()")
    next_frames(page)
    assert page.inner_text("#calibrate-lost") == (
        "Logitech G29 Driving Force Racing Wheel is not connected any more: press a pedal to wake it."
    )
    page.evaluate("() => window.__fakePad.plug(window.__fakePad.state.id, '', [-0.5, 1, 1, 1, 0, 0], 16)")
    next_frames(page)
    assert page.is_hidden("#calibrate-lost") and "wake" not in visible_text(page)

    page.check("#details-toggle")
    assert page.is_visible("#calibrate-dead-zone")
    page.wait_for_selector("#calibrate-raw", state="visible")  # its bars come with the next input poll
    found = page.inner_text("#calibrate-found")
    assert "Steering is axis 0." in found and "The brake is axis 3." in found
    shoot(page, "8_calibrate_details", show="#calibrate-raw")
    page.uncheck("#details-toggle")
    assert page.is_hidden("#calibrate-dead-zone")
    page.click("#calibrate-save")
    page.wait_for_selector("#screen-race:not([hidden])")
    calibration = participant_row(live_server, "wheel02")["calibration"]
    assert calibration["steering"] == {
        "control": {"kind": "axis", "index": 0},
        "centre": 0.0,
        "left": -1.0,
        "right": 1.0,
    }
    assert calibration["brake"] == {"control": {"kind": "axis", "index": 3}, "rest": 1.0, "pressed": -1.0}
    assert page.errors == []

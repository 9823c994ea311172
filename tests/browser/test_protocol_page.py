"""A participant joins by a self-registration link in a real chromium, reads the start and
between-block instructions, races (simulated clock), reloads on an instruction screen and is
shown it again, and ends on the end screen (continued with a gamepad button)."""

from __future__ import annotations

from tests.support.browser import artifact
from tests.support.join_page import (
    database,
    next_frames,
    open_page,
    page_state,
    participant_row,
    press_pad_button,
    trials_of,
    wait_for,
    wait_phase,
)

PROTOCOL = """
name: page test
controllers: [conventional, mixed]
order: blocked
trials_per_controller: 1
practice: 0
instructions:
  start: "# Welcome to the study\\n\\nYou will race **{trials}** times, in {blocks} blocks."
  before_block: "## Block {block} of {blocks}\\n\\nThis block has {trials} race."
  end: "## All done\\n\\nThat was the last race."
self_registration: {enabled: true, study_code: web-study, cap: 5}
"""
FAST = {"tick_pause_ms": 50.0, "settings_overrides": ["trial.duration_s=4"], "max_stale_share": 1.0}
"""4 s races (20 ticks) at 50 ms of real time per tick; every trial counts whatever its input
health (this test is about the screens between them, not the input)."""


def showing(page, screen: str) -> bool:
    """The instruction screen ``screen`` is on the page."""
    return page.is_visible("#screen-instructions") and page.evaluate(
        "(s) => window.__racelab.instructions && window.__racelab.instructions.screen === s", screen
    )


def keyboard_check(page) -> None:
    page.wait_for_selector("#screen-check:not([hidden])")
    for key in ("ArrowLeft", "ArrowRight", "ArrowUp", "ArrowDown"):
        page.keyboard.press(key)
    next_frames(page)
    page.click("#check-keyboard-continue")
    page.wait_for_selector("#screen-race:not([hidden])")


def race(page, trial: int) -> None:
    wait_phase(page, "ready", trial=trial)
    page.keyboard.down("ArrowUp")
    page.keyboard.press("Enter")
    wait_phase(page, "running", trial=trial)


def test_a_participant_joins_by_link_reads_the_instructions_and_races(browser, live_server_factory, tmp_path):
    path = tmp_path / "study.yaml"
    path.write_text(PROTOCOL, encoding="utf-8")
    server = live_server_factory(protocol=path, **FAST)
    page = open_page(browser, f"{server.http}/join/web-study?pid=WEB_01")
    page.wait_for_selector("#screen-consent:not([hidden])")
    href = wait_for(
        lambda: (lambda h: "token" not in h and h)(page.evaluate("() => location.href")), page=page
    )
    assert href == f"{server.http}/join"  # the credential left the address bar
    page.click("#consent-agree")

    # the start screen, before the input check; Enter on the focused Continue goes on
    wait_for(lambda: showing(page, "start"), what="the start screen")
    assert page.inner_text("#instructions-text h1") == "Welcome to the study"
    assert "You will race 2 times, in 2 blocks." in page.inner_text("#instructions-text")
    assert page.evaluate("() => document.activeElement.id") == "instructions-continue"
    page.screenshot(path=str(artifact("instructions-start.png")))
    page.keyboard.press("Enter")
    wait_for(lambda: showing(page, "block-0"), what="the first block's screen")
    assert page.inner_text("#instructions-text h2") == "Block 1 of 2"
    page.keyboard.press("Space")
    keyboard_check(page)

    race(page, 1)  # block 1
    wait_for(
        lambda: showing(page, "block-1"),
        timeout=60,
        what="the screen between the blocks",
        page=page,
        message=lambda: (
            page_state(page),
            page.evaluate("() => [document.body.dataset.screen, window.__racelab.instructions]"),
            page.errors,
        ),
    )
    page.keyboard.up("ArrowUp")
    assert page.inner_text("#instructions-text h2") == "Block 2 of 2"
    assert page_state(page)["phase"] == "instructions" and page_state(page)["screen"] == "block-1"
    page.screenshot(path=str(artifact("instructions-between-blocks.png")))
    (first,) = trials_of(server, "WEB_01")
    assert first["status"] == "finished" and first["controller"] == "conventional"  # participant 0: AB

    page.reload()  # the same screen again, straight after the reload
    wait_for(lambda: showing(page, "block-1"), what="the between-block screen after the reload")
    page.click("#instructions-continue")
    keyboard_check(page)
    race(page, 2)  # block 2

    # the end screen: a gamepad button continues it
    wait_for(lambda: showing(page, "end"), timeout=60, what="the end screen", page=page)
    page.keyboard.up("ArrowUp")
    page.evaluate(
        "() => window.__fakePad.plug('Xbox 360 Controller (STANDARD GAMEPAD)', 'standard', [0, 0, 0, 0], 17)"
    )
    next_frames(page)
    press_pad_button(page, 0)
    page.wait_for_selector("#screen-thanks:not([hidden])", timeout=30_000)

    person = participant_row(server, "WEB_01")
    assert person["registered_via"] == "web-study" and person["status"] == "done"
    with database(server) as conn:
        views = [dict(r) for r in conn.execute("SELECT * FROM instruction_views ORDER BY shown_at, screen")]
    assert [v["screen"] for v in views] == ["start", "block-0", "block-1", "end"]
    assert all(v["continued_at"] is not None for v in views)
    assert [t["controller"] for t in trials_of(server, "WEB_01")] == ["conventional", "mixed"]
    assert page.errors == []

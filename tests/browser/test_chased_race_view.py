"""A race against several chasers on the participant's page in chromium: the top view and the Viser
view draw every robot, each in its own colour."""

from __future__ import annotations

from tests.browser.test_race_view import IN_FRAME, SMALL, keyboard_to_race, viser_frame
from tests.server.test_chased_race import start_layout
from tests.support.browser import artifact
from tests.support.join_page import open_page, wait_for, wait_phase

PIXELS = """(colour) => {
  const canvas = document.getElementById("minimap");
  const data = canvas.getContext("2d").getImageData(0, 0, canvas.width, canvas.height).data;
  let n = 0;
  for (let i = 0; i < data.length; i += 4) {
    if (Math.abs(data[i] - colour[0]) + Math.abs(data[i + 1] - colour[1]) + Math.abs(data[i + 2] - colour[2]) < 12) n++;
  }
  return n;
}"""
COLOURS = {
    "ego": (30, 90, 230),
    "participant": (220, 40, 40),
    "orange": (235, 140, 0),
    "green": (40, 160, 70),
}
"""The documented colours: ego blue, the participant's robot red, the other chasers orange and green."""


def test_every_robot_of_the_race_is_drawn_in_its_colour(browser, live_server_factory):
    server = live_server_factory(viser=True)
    with server.client() as http:
        made = http.post(
            "/api/participants",
            json={"id": "multi01", "practice": 0, "trials_per_controller": 1, "race": "level1+human+level2"},
        ).json()
    page = open_page(browser, server.http + made["join_url"], fake_gamepad=False, size=SMALL)
    keyboard_to_race(page)
    wait_phase(page, "ready", trial=1)
    _, starts = start_layout(made["plan"]["trials"][0]["seed"], 3)

    frame = viser_frame(page)
    expected = {"/race/chasers/0": starts[0], "/race/opponent": starts[1], "/race/chasers/2": starts[2]}
    for name, (x, y) in expected.items():
        drawn = wait_for(
            lambda name=name: (node := frame.evaluate(IN_FRAME, name)) and node["visible"] and node,
            timeout=60,
            what=f"{name} in the Viser view",
        )
        assert abs(drawn["x"] - x) < 1e-4 and abs(drawn["y"] - y) < 1e-4, name
    assert frame.evaluate(IN_FRAME, "/race/chasers/1") is None  # the participant's is the opponent

    counts = {name: page.evaluate(PIXELS, list(colour)) for name, colour in COLOURS.items()}
    assert all(n > 20 for n in counts.values()), counts  # every robot on the top view
    page.screenshot(path=str(artifact("chased_race_ready.png")))
    assert page.errors == []

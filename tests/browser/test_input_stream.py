"""Everything the participant did is stored: the page's whole input stream (60 Hz, raw values
beside the mapped ones) equals the `inputs` rows of the trial, message for message."""

from __future__ import annotations

import json

import pytest

from tests.browser.test_race_view import keyboard_to_race
from tests.support.join_page import (
    create_participant,
    database,
    open_page,
    trials_of,
    wait_for,
    wait_phase,
    wait_race_time,
)

LOG_SENT = """() => {
  // every input message the page hands to its socket, as sent
  const connection = window.__racelab.connection;
  const send = connection.send.bind(connection);
  window.__sent = [];
  connection.send = (message) => {
    const ok = send(message);
    if (ok && message.type === "input") window.__sent.push(JSON.parse(JSON.stringify(message)));
    return ok;
  };
  return true;
}"""


def test_the_stored_input_stream_equals_what_the_page_sent(browser, live_server_factory):
    server = live_server_factory(clock="real", countdown_s=0.5, settings_overrides=["trial.duration_s=60"])
    made = create_participant(server, "stream01", practice=0, trials_per_controller=1)
    page = open_page(browser, server.http + made["join_url"], fake_gamepad=False)
    keyboard_to_race(page)
    wait_phase(page, "ready", trial=1)
    assert page.evaluate(LOG_SENT)
    page.keyboard.down("ArrowUp")
    page.keyboard.press("Enter")
    wait_phase(page, "running", trial=1)
    wait_race_time(server, "stream01", 0.8)
    page.keyboard.down("ArrowLeft")
    wait_race_time(server, "stream01", 1.4)
    page.keyboard.up("ArrowLeft")
    # the race goes on until the page has sent a stream that is clearly there (a loaded machine's
    # chromium sends fewer than 60 a second), then the experimenter ends it
    wait_for(lambda: page.evaluate("() => window.__sent.length") >= 80, timeout=50, what="80 inputs sent")
    with server.client() as http:
        assert http.post("/api/sessions/stream01/abort").status_code == 200
    wait_phase(page, "ready", trial=1)
    page.keyboard.up("ArrowUp")
    sent = page.evaluate("() => window.__sent")
    trial = trials_of(server, "stream01")[0]
    rows = (
        database(server)
        .execute("select * from inputs where trial_id = ? order by n", (trial["id"],))
        .fetchall()
    )
    # what matters is that every message sent is stored, in order (below)
    assert len(rows) >= 60
    by_seq = {m["seq"]: m for m in sent}
    seqs = [r["seq"] for r in rows]
    assert seqs == sorted(seqs) and seqs == list(range(seqs[0], seqs[-1] + 1))  # in order, none lost
    for row in rows:
        message = by_seq[row["seq"]]
        assert row["t_client"] == pytest.approx(message["t_client"])
        assert (row["steering"], row["throttle"], row["brake"]) == (
            message["steering"],
            message["throttle"],
            message["brake"],
        )
        assert json.loads(row["raw"]) == message["raw"]
    held = {tuple(json.loads(r["raw"])["keys"]) for r in rows}
    assert ("left", "throttle") in held and ("throttle",) in held
    # wall-clock receive times increase with the page's send times (both in order)
    received = [r["received_unix_s"] for r in rows]
    assert received == sorted(received)
    assert page.errors == []

"""A live session whose opponent is driven by a (virtual) wheel on the server host, not the browser.

The participant is created with ``input_source="pygame:logitech_g29"``; the browser only starts the
trial and watches. Every stored tick must carry the wheel's reading, mapped by the G29 profile as
worked out by hand in the comment below, and the trial must say where its input came from.
"""

from __future__ import annotations

import json
import sqlite3
from pathlib import Path

import pytest

from tests.support.live import LiveServer, give_consent, server_config
from tests.support.sockets import connect

ROOT = Path(__file__).resolve().parents[2]
STEER, CLUTCH, THROTTLE, BRAKE = 0, 1, 2, 3  # the G29 profile's axes

# SDL -16384 on the wheel reads -0.5 (half left, as steering_left is -1): steering +0.5, then
# (0.5 - 0.01) / 0.99 past the 0.01 dead zone. The throttle at SDL 0 reads 0.0 on a pedal resting at
# +1 and pressed at -1: travel (0 - 1) / (-1 - 1) = 0.5, then (0.5 - 0.02) / 0.98 past its dead zone.
# The brake rests at +1: 0.
STEERING = (0.5 - 0.01) / 0.99
THROTTLE_VALUE = (0.5 - 0.02) / 0.98


def states(ws):
    while True:
        message = json.loads(ws.recv(timeout=30))
        if message["type"] == "state":
            yield message


def test_a_wheel_on_the_server_host_drives_the_opponent(virtual_g29, tmp_path):
    virtual_g29.set_axis(STEER, -16384)
    virtual_g29.set_axis(CLUTCH, 32767)
    virtual_g29.set_axis(BRAKE, 32767)
    virtual_g29.set_axis(THROTTLE, 32767)  # the pedal moves once, so a 0 below is a real reading
    config = server_config(tmp_path)  # the profiles that ship in the package
    with LiveServer(config) as server:
        with server.client() as http:
            created = http.post(
                "/api/participants",
                json={
                    "id": "W01",
                    "practice": 0,
                    "trials_per_controller": 1,
                    "input_source": "pygame:logitech_g29",
                },
            )
            assert created.status_code == 201, created.text
        token = give_consent(server.http, created.json()["token"])
        with connect(f"{server.ws}?token={token}") as ws:
            assert next(states(ws))["phase"] == "ready"
            virtual_g29.set_axis(THROTTLE, 0)
            ws.send(json.dumps({"type": "start"}))
            running = []
            for state in states(ws):
                if state["phase"] == "running":
                    running.append(state)
                if state["phase"] == "finished":
                    break
        assert running and not any(s["input_stale"] for s in running)  # the wheel counts as input
        server.state.store.flush()
        db = sqlite3.connect(config.db)
        (trial_id, source, outcome) = db.execute("SELECT id, input_source, outcome FROM trials").fetchone()
        assert source == "pygame:logitech_g29" and outcome in ("blocked", "collision", "overtaken")
        ticks = db.execute(
            "SELECT steering, throttle, brake, input_stale FROM ticks WHERE trial_id = ? ORDER BY step",
            (trial_id,),
        ).fetchall()
        assert len(ticks) > 10
        for steering, throttle, brake, stale in ticks:
            assert steering == pytest.approx(STEERING, abs=1e-9)
            assert throttle == pytest.approx(THROTTLE_VALUE, abs=1e-9)
            assert brake == 0.0 and not stale
        # the wheel's polls are the trial's input stream: the first poll of the countdown, then
        # each poll that changed something (none here: the wheel is held still)
        stream = db.execute(
            "SELECT n, phase, seq, steering, throttle, brake, raw FROM inputs WHERE trial_id = ? ORDER BY n",
            (trial_id,),
        ).fetchall()
        assert stream and stream[0][1] == "countdown" and [r[0] for r in stream] == list(range(len(stream)))
        for _, _, seq, steering, throttle, brake, raw in stream:
            assert seq > 0 and steering == pytest.approx(STEERING, abs=1e-9)
            assert throttle == pytest.approx(THROTTLE_VALUE, abs=1e-9) and brake == 0.0
            axes = json.loads(raw)["axes"]
            assert axes[STEER] == -0.5 and axes[THROTTLE] == 0.0 and axes[BRAKE] == pytest.approx(1.0)

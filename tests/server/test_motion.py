"""What the page animates: each running state's arcs lead from the step's start to its end, and
the robot's plan reaches a participant only when the experimenter allows it."""

from __future__ import annotations

import asyncio
import json
import math
import sqlite3

import pytest

from tests.server.test_live_race import drive_one_trial, replay
from tests.support.live import LiveServer, give_consent, server_config


def arc_end(segment: dict, dt: float, y_min: float, y_max: float) -> tuple[float, float]:
    """Unicycle moved dt with constant (v, w), written out here independently of app/viz/motion."""
    x, y, th, v, w = (segment[k] for k in ("x", "y", "theta", "v", "w"))
    if abs(w) < 1e-12:
        x, y = x + v * dt * math.cos(th), y + v * dt * math.sin(th)
    else:
        x += v / w * (math.sin(th + w * dt) - math.sin(th))
        y -= v / w * (math.cos(th + w * dt) - math.cos(th))
    return x, min(max(y, y_min), y_max)


def _race(server) -> list[dict]:
    with server.client() as http:
        made = http.post("/api/participants", json={"id": "m01", "practice": 0, "trials_per_controller": 1})
        assert made.status_code == 201, made.text
    states, errors, _ = asyncio.run(
        drive_one_trial(f"{server.ws}?token={give_consent(server.http, made.json()['token'])}")
    )
    assert errors == []
    return states


def test_each_running_state_carries_the_arcs_that_lead_to_it(live_server):
    states = _race(live_server)
    running = [s for s in states if s["phase"] == "running" and s["t"] > 0]
    assert len(running) > 20
    track = live_server.state.sessions.settings.track
    turning = 0
    for s in running:
        motion = s["motion"]
        assert motion["duration"] == pytest.approx(0.2)
        for robot in ("ego", "opponent"):
            end = arc_end(motion[robot], 0.2, track.y_min, track.y_max)
            assert end == pytest.approx((s[robot]["x"], s[robot]["y"]), abs=1e-9)
        turning += abs(motion["opponent"]["w"]) > 0.1
    assert turning >= 5  # the script steers: the arcs are curves, not straight jumps
    for s in states:
        if s["phase"] in ("countdown", "ready", "finished"):
            assert s["motion"]["duration"] == 0.0  # standing: nothing to animate


def test_the_experimenter_can_show_the_plan_to_participants(tmp_path):
    server = LiveServer(server_config(tmp_path, participant_view=["plans", "belief"]))
    with server:
        running = [s for s in _race(server) if s["phase"] == "running"]
    assert all(len(s["mixed"]) == 25 and len(s["best"]) == 25 for s in running[1:])
    assert any(s["belief"] != [1 / 3] * 3 for s in running)


def test_sub_steps_stream_the_human_robots_arcs_between_states(tmp_path):
    """With 5 sub-steps the page gets, between two states, a motion message per sub-step: 0.04 s
    arcs that chain (each starts where the previous one ends) and end at the next state."""
    import websockets

    server = LiveServer(
        server_config(tmp_path, settings_overrides=["trial.human_substeps=5", "trial.duration_s=12"])
    )

    async def drive(url: str) -> list[dict]:
        out = []
        async with websockets.connect(url) as ws:
            await ws.send(json.dumps({"type": "start"}))
            seq = 0
            while True:
                message = json.loads(await asyncio.wait_for(ws.recv(), timeout=30))
                out.append(message)
                if message["type"] == "state" and message["phase"] == "finished":
                    return out
                if message["type"] == "motion" or (
                    message["type"] == "state" and message["phase"] in ("countdown", "running")
                ):
                    seq += 1  # an answer to every state and sub-step: the input changes inside steps
                    steering = 0.8 if (seq // 7) % 2 else -0.8
                    await ws.send(
                        json.dumps(
                            {
                                "type": "input",
                                "seq": seq,
                                "t_client": seq,
                                "steering": steering,
                                "throttle": 1,
                                "brake": 0,
                            }
                        )
                    )

    with server:
        with server.client() as http:
            made = http.post(
                "/api/participants", json={"id": "s01", "practice": 0, "trials_per_controller": 1}
            )
        messages = asyncio.run(drive(f"{server.ws}?token={give_consent(server.http, made.json()['token'])}"))
        track = server.state.sessions.settings.track
        server.state.store.flush()
        db = sqlite3.connect(server.config.db)
        db.row_factory = sqlite3.Row
        trial = db.execute("select * from trials where participant_id = 's01'").fetchone()
        ticks = db.execute("select * from ticks where trial_id = ? order by step", (trial["id"],)).fetchall()
        # every step stored the five inputs its sub-steps used, and the steering changed inside steps
        substeps = [json.loads(t["substep_inputs"]) for t in ticks]
        assert all(len(s) == 5 for s in substeps)
        assert any(len({tuple(i) for i in s}) > 1 for s in substeps)
        # so racelab replay races the sub-stepped trial again exactly
        replayed = replay(server.config.db, trial["id"], trial["controller"])
        assert replayed["outcome"] == trial["outcome"]
        assert math.isclose(replayed["time_s"], trial["time_s"], abs_tol=1e-6)
        assert math.isclose(replayed["final_gap"], trial["final_gap"], abs_tol=1e-9)
    motions = [m for m in messages if m["type"] == "motion"]
    assert len(motions) > 40
    chained = 0
    previous = None
    for m in messages:
        motion = m["motion"]
        if m["type"] == "state" and (m["phase"] != "running" or m["t"] == 0):
            previous = None
            continue
        assert motion["duration"] == pytest.approx(0.04)
        if previous is not None:
            end = arc_end(previous["opponent"], 0.04, track.y_min, track.y_max)
            assert end == pytest.approx((motion["opponent"]["x"], motion["opponent"]["y"]), abs=1e-9)
            chained += 1
        previous = motion
    assert chained > 40

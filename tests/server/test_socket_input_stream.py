"""The participant's whole input stream is stored: every message of a trial's countdown and race.

A real websocket client sends input at 60 Hz on its own clock (with raw device values) through a
whole trial on a real-clock server; the stored ``inputs`` rows must be exactly what it sent, in
order, up to the few messages still in flight when the trial ended; every tick carries its
wall-clock time.
"""

from __future__ import annotations

import asyncio
import json
import sqlite3
import time

import websockets

from tests.support.live import LiveServer, give_consent, server_config
from tests.support.racer import INPUT_HZ, input_message

IN_FLIGHT = 6
"""Messages the client may have sent after the server ended the trial, before it saw so [-]."""


async def send_through_a_trial(url: str) -> tuple[list[dict], float, float]:
    """Start, send input at 60 Hz from the countdown until 'finished' arrives; (sent, t0, t1) [s]."""
    sent: list[dict] = []
    async with websockets.connect(url) as ws:
        assert json.loads(await ws.recv())["phase"] == "ready"
        began = time.time()
        await ws.send(json.dumps({"type": "start"}))
        finished = asyncio.Event()

        async def send() -> None:
            while json.loads(await ws.recv())["phase"] != "countdown":
                pass
            next_at = time.monotonic()
            receiving = asyncio.ensure_future(receive())
            while not finished.is_set():
                message = input_message(len(sent) + 1, round(time.monotonic() * 1e3, 3))
                await ws.send(json.dumps(message))
                sent.append(message)
                next_at += 1.0 / INPUT_HZ
                await asyncio.sleep(max(0.0, next_at - time.monotonic()))
            await receiving

        async def receive() -> None:
            while True:
                message = json.loads(await ws.recv())
                if message.get("phase") == "finished":
                    finished.set()
                    return

        await send()
        return sent, began, time.time()


def test_a_whole_trials_input_stream_is_stored_as_sent(tmp_path):
    config = server_config(tmp_path, clock="real", countdown_s=0.6, settings_overrides=["trial.duration_s=3"])
    with LiveServer(config) as server:
        with server.client() as http:
            created = http.post(
                "/api/participants", json={"id": "s01", "practice": 0, "trials_per_controller": 1}
            )
        token = give_consent(server.http, created.json()["token"])
        sent, began, ended = asyncio.run(send_through_a_trial(f"{server.ws}?token={token}"))
        server.state.store.flush()
    db = sqlite3.connect(config.db)
    (trial_id, status, steps) = db.execute(
        "SELECT id, status, steps FROM trials WHERE participant_id = 's01'"
    ).fetchone()
    assert status == "finished"
    rows = db.execute(
        "SELECT n, participant_id, phase, seq, t_client, received_unix_s, steering, throttle, brake, raw "
        "FROM inputs WHERE trial_id = ? ORDER BY n",
        (trial_id,),
    ).fetchall()
    stored = [
        {
            "type": "input",
            "seq": seq,
            "t_client": t_client,
            "steering": steering,
            "throttle": throttle,
            "brake": brake,
            "raw": json.loads(raw),
        }
        for _, _, _, seq, t_client, _, steering, throttle, brake, raw in rows
    ]
    assert stored == sent[: len(stored)] and len(sent) - IN_FLIGHT <= len(stored)
    assert len(stored) >= 0.8 * INPUT_HZ * (0.6 + steps * 0.2)  # the countdown and the race at 60 Hz
    assert [r[0] for r in rows] == list(range(len(rows))) and {r[1] for r in rows} == {"s01"}
    phases = [r[2] for r in rows]
    assert phases[0] == "countdown" and phases[-1] == "running"
    assert phases == sorted(phases)  # every countdown message before every race message
    received = [r[5] for r in rows]
    assert received == sorted(received) and began <= received[0] and received[-1] <= ended
    walls = [
        r[0]
        for r in db.execute("SELECT wall_unix_s FROM ticks WHERE trial_id = ? ORDER BY step", (trial_id,))
    ]
    assert len(walls) == steps > 5 and all(began <= w <= ended for w in walls)
    gaps = [b - a for a, b in zip(walls, walls[1:], strict=False)]
    assert all(0.1 < g < 0.4 for g in gaps)  # one tick every 0.2 s of wall time

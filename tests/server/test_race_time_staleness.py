"""Under the simulated clock input staleness is judged in race time, and race time does not outrun
a page that still sends (app/live/clock.py): a slow sender is never stale, a silent one is."""

from __future__ import annotations

import asyncio
import json
import sqlite3
import time
from concurrent.futures import ThreadPoolExecutor

import pytest
import websockets

from app.live.clock import SimulatedClock
from app.live.latch import InputLatch
from app.live.protocol import InputMessage
from tests.support.join_page import create_participant
from tests.support.live import give_consent

DT = 0.2
"""The race's step [s]."""


def message(seq: int) -> InputMessage:
    return InputMessage(type="input", seq=seq, t_client=0.0, steering=0.0, throttle=1.0, brake=0.0)


async def race(clock: SimulatedClock, latch: InputLatch, steps: int, *, every_s: float | None, paced: bool):
    """``steps`` ticks from race time 0 reading the latch (stale or not, each), while a sender
    latches a message at once and then every ``every_s`` of real time (None: that one only)."""
    latch.open_connection()
    latch.latch(message(0), 1)

    async def send() -> None:
        seq = 0
        while every_s is not None:
            await asyncio.sleep(every_s)
            seq += 1
            latch.latch(message(seq), 1)

    sender = asyncio.create_task(send())
    stale = []
    with ThreadPoolExecutor(1) as pool:
        ticks = clock.ticks(
            DT,
            DT,
            lambda: latch.read()[2],
            lambda _: len(stale) < steps,
            pool,
            goes_stale_at=latch.goes_stale_at if paced else None,
        )
        async for _late, is_stale in ticks:
            stale.append(is_stale)
    sender.cancel()
    return stale


def test_a_page_slower_than_race_time_is_never_stale():
    # a message every 0.15 s of real time; race time would pass 0.2 s in about 1 ms of it
    clock = SimulatedClock(pause_s=0.001)
    stale = asyncio.run(race(clock, InputLatch(clock), 15, every_s=0.15, paced=True))
    assert stale == [False] * 15 and clock.now() == pytest.approx(DT * 15)


def test_without_the_rule_the_same_page_goes_stale():
    clock = SimulatedClock(pause_s=0.001)
    stale = asyncio.run(race(clock, InputLatch(clock), 20, every_s=0.3, paced=False))
    assert sum(stale) >= 15  # stale from the third step on: about 200 steps are due before the next message


def test_a_silent_page_goes_stale_after_half_a_second_of_race_time_and_waits_once():
    clock = SimulatedClock(pause_s=0.001, input_patience_s=0.3)
    begun = time.monotonic()
    stale = asyncio.run(race(clock, InputLatch(clock), 10, every_s=None, paced=True))
    waited = time.monotonic() - begun
    # received at race time 0: 0.2 and 0.4 s old at the first two steps, 0.6 s > 0.5 s from the third
    assert stale == [False, False] + [True] * 8
    assert 0.3 <= waited < 3 * 0.3  # the patience once, before the third step, not at each of the 8


def test_a_server_under_the_simulated_clock_keeps_a_slow_page_fresh(live_server_factory):
    server = live_server_factory(tick_pause_ms=10.0, settings_overrides=["trial.duration_s=4"])
    made = create_participant(server, "slow01", practice=0, trials_per_controller=1)
    token = give_consent(server.http, made["token"])

    async def slow_page() -> list[dict]:
        """Starts, then sends input every 0.3 s of real time (6 s of race time at 10 ms a tick)."""
        states: list[dict] = []
        async with websockets.connect(f"{server.ws}?token={token}") as ws:
            await ws.send(json.dumps({"type": "start"}))

            async def send() -> None:
                seq = 0
                while True:
                    seq += 1
                    await ws.send(
                        json.dumps(
                            {"type": "input", "seq": seq, "t_client": seq * 300.0}
                            | {"steering": 0.0, "throttle": 1.0, "brake": 0.0}
                        )
                    )
                    await asyncio.sleep(0.3)

            sender = asyncio.create_task(send())
            while not (states and states[-1]["phase"] in ("finished", "done")):
                state = json.loads(await asyncio.wait_for(ws.recv(), timeout=30))
                if state["type"] == "state":
                    states.append(state)
                    assert not (state["phase"] == "ready" and state.get("aborted")), state
            sender.cancel()
        return states

    states = asyncio.run(slow_page())
    assert "running" in [s["phase"] for s in states]
    server.state.store.flush()
    db = sqlite3.connect(server.config.db)
    (trial_id, status, health), *others = db.execute("SELECT id, status, input_health FROM trials").fetchall()
    stale = [s for (s,) in db.execute("SELECT input_stale FROM ticks WHERE trial_id = ?", (trial_id,))]
    assert not others and status == "finished" and len(stale) == 20
    assert sum(stale) == 0 and json.loads(health)["stale_ticks"] == 0

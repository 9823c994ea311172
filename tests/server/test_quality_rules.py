"""A rule beyond the stale one, live: with max_hidden_share 0 a race whose page reported itself
hidden is stored 'invalid' with that rule and the rules in force, and repeated; the same trial
raced with the page visible counts. A real server and a real websocket client."""

from __future__ import annotations

import asyncio
import json
import sqlite3

import pytest
import websockets

from tests.support.driver import SHORT_TRIALS, script_input
from tests.support.live import LiveServer, give_consent, server_config


def health(visible: bool) -> str:
    return json.dumps(
        {
            "type": "health",
            "fps": 60.0,
            "input_hz": 60.0,
            "focused": True,
            "visible": visible,
            "device": "keyboard",
        }
    )


async def race_once(ws, visible: bool, seq: int) -> tuple[dict, int]:
    """Send start and drive until the session is ready or done again; the last state, the last seq."""
    await ws.send(health(visible))
    await ws.send(json.dumps({"type": "start"}))
    raced = False
    while True:
        message = json.loads(await asyncio.wait_for(ws.recv(), timeout=60))
        if message["type"] != "state":
            continue
        if message["phase"] in ("countdown", "running"):
            raced = raced or message["phase"] == "running"
            seq += 1
            if seq % 10 == 0:  # a report about twice a second of the race's 5 Hz, as the page does
                await ws.send(health(visible))
            await ws.send(
                json.dumps(
                    {"type": "input", "seq": seq, "t_client": seq * 16.7, **script_input(message["t"])}
                )
            )
        elif raced and message["phase"] in ("ready", "done", "finished"):
            return message, seq


async def drive(url: str) -> list[dict]:
    async with websockets.connect(url) as ws:
        assert json.loads(await ws.recv())["phase"] == "ready"
        hidden, seq = await race_once(ws, visible=False, seq=0)
        shown, _ = await race_once(ws, visible=True, seq=seq)
        return [hidden, shown]


@pytest.fixture
def server(tmp_path):
    config = server_config(tmp_path, settings_overrides=SHORT_TRIALS, max_hidden_share=0.0)
    with LiveServer(config) as live:
        yield live


def test_a_hidden_page_makes_the_trial_invalid_by_its_rule(server):
    with server.client() as http:
        made = http.post("/api/participants", json={"id": "h01", "practice": 0, "trials_per_controller": 1})
        token = give_consent(server.http, made.json()["token"])
    hidden, shown = asyncio.run(drive(f"{server.ws}?token={token}"))
    assert hidden["phase"] == "ready" and "the race page was hidden for" in hidden["aborted"]
    assert shown["phase"] in ("finished", "ready")
    server.state.store.flush()
    rows = (
        sqlite3.connect(server.config.db)
        .execute("SELECT status, plan_index, abort_reason, input_health FROM trials ORDER BY id")
        .fetchall()
    )
    (status1, index1, reason1, record1), (status2, index2, _, record2) = rows[0], rows[1]
    first, second = json.loads(record1), json.loads(record2)
    assert (status1, status2) == ("invalid", "finished") and index1 == index2 == 0  # repeated
    assert first["failed"] == ["max_hidden_share"] and first["valid"] is False
    assert first["hidden_ticks"] > 0 and first["hidden_ticks"] + first["unreported_ticks"] == first["ticks"]
    assert first["rules"]["max_hidden_share"] == 0.0 and first["rules"]["max_stale_share"] == 0.05
    assert reason1.startswith(f"the race page was hidden for {first['hidden_share']:.0%} of the race")
    assert second["hidden_ticks"] == 0 and second["valid"] is True and second["failed"] == []
    with server.client() as http:
        data = http.get("/api/results").json()
    assert data["excluded"]["not_finished"] == {"invalid": 1}
    assert data["excluded"]["data_quality"]["by_rule"] == {"max_hidden_share": 1}
    assert data["rules"]["in_force"]["max_hidden_share"] == 0.0
    quality = {q["status"]: q for q in data["quality"]}
    assert (
        quality["invalid"]["failed"] == ["max_hidden_share"]
        and quality["invalid"]["excluded_by"] == "invalid"
    )
    assert quality["finished"]["excluded_by"] is None and quality["finished"]["hidden_share"] == 0.0

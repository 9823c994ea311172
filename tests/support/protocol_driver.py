"""A scripted participant who reads the instruction screens (HTTP Continue) between races."""

from __future__ import annotations

import asyncio
import json
from dataclasses import dataclass, field

import httpx
import websockets

from tests.support.driver import script_input


@dataclass
class StudyLog:
    """What the participant saw: each state's phase (and screen) in order, and the screens' HTML."""

    phases: list[tuple[str, str | None]] = field(default_factory=list)
    screens: dict[str, str] = field(default_factory=dict)
    outcomes: list[str] = field(default_factory=list)


async def run_study(base_url: str, token: str, *, log: StudyLog | None = None) -> StudyLog:
    """Follow the plan to the end: Continue on every instruction screen, race every trial."""
    log = log or StudyLog()
    headers = {"Authorization": f"Bearer {token}"}
    ws_url = base_url.replace("http://", "ws://") + f"/ws?token={token}"
    seq = 0
    async with (
        httpx.AsyncClient(base_url=base_url, headers=headers, timeout=30) as http,
        websockets.connect(ws_url) as ws,
    ):
        last = None
        while True:
            message = json.loads(await asyncio.wait_for(ws.recv(), timeout=60))
            if message["type"] != "state":
                continue
            phase, screen = message["phase"], message["screen"]
            new = (phase, screen) != last
            if new:
                log.phases.append((phase, screen))
                last = (phase, screen)
            if phase == "instructions" and new:
                shown = (await http.get("/api/me/instructions")).json()
                assert shown["screen"] == screen, (shown, screen)
                log.screens[screen] = shown["html"]
                answer = await http.post(f"/api/me/instructions/{screen}/continue")
                assert answer.status_code == 200, answer.text
            elif phase == "ready" and new:
                await ws.send(json.dumps({"type": "start"}))
            elif phase in ("countdown", "running"):
                seq += 1
                values = script_input(message["t"])
                await ws.send(json.dumps({"type": "input", "seq": seq, "t_client": seq * 16.7, **values}))
            elif phase == "finished" and new:
                log.outcomes.append(message["outcome"])
            elif phase == "done":
                return log

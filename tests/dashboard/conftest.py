"""A live server shared by the dashboard's API tests: one participant who raced both controllers."""

from __future__ import annotations

from dataclasses import dataclass

import httpx
import pytest

from tests.support.driver import SHORT_TRIALS, DriveLog, ScriptedParticipant
from tests.support.live import LiveServer, give_consent, server_config


@dataclass
class RacedServer:
    """The server, the experimenter's client, participant p01's token and what p01's races saw."""

    server: LiveServer
    http: httpx.Client
    participant_token: str
    plan: dict
    log: DriveLog


@pytest.fixture(scope="session")
def raced(tmp_path_factory) -> RacedServer:
    """p01 (no practice, one trial per controller: the same start seed) raced by a script, stored."""
    config = server_config(tmp_path_factory.mktemp("raced"), settings_overrides=SHORT_TRIALS)
    with LiveServer(config) as server, server.client() as http:
        created = http.post(
            "/api/participants", json={"id": "p01", "practice": 0, "trials_per_controller": 1}
        )
        assert created.status_code == 201, created.text
        token = give_consent(server.http, created.json()["token"])
        driver = ScriptedParticipant(f"{server.ws}?token={token}", trials=2, wait_for_go=False).start()
        log = driver.join()
        server.state.store.flush()
        yield RacedServer(server, http, token, created.json()["plan"], log)

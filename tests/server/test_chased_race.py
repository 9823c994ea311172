"""A participant against the ego with simulated chasers beside them ('human+level1'): a real
uvicorn server, a real WebSocket client, read back from the SQLite file."""

from __future__ import annotations

import asyncio
import json
import sqlite3

import numpy as np
import pytest
import websockets

from controllers.config import Settings
from tests.server.test_live_race import replay
from tests.support.live import give_consent
from tests.support.viser_file import decode

SHORT = ["trial.duration_s=8"]
"""Races of at most 8 s (40 steps)."""


def create(server, pid: str, race: str, **more):
    with server.client() as http:
        return http.post(
            "/api/participants",
            json={
                "id": pid,
                "practice": 0,
                "trials_per_controller": 1,
                "controllers": ["mixed"],
                "race": race,
            }
            | more,
        )


async def race_once(url: str, clock_of, throttle: float) -> list[dict]:
    """Start the trial, answer every countdown and running state with straight driving at
    ``throttle`` (in step with the session's lockstep clock); every state until the next ready."""
    states: list[dict] = []
    seq = 0
    async with websockets.connect(url) as ws:
        assert json.loads(await ws.recv())["phase"] == "ready"
        clock = clock_of()
        await ws.send(json.dumps({"type": "start"}))
        while True:
            message = json.loads(await asyncio.wait_for(ws.recv(), timeout=30))
            assert message["type"] == "state", message
            states.append(message)
            if message["phase"] in ("countdown", "running"):
                seq += 1
                values = {"steering": 0.0, "throttle": throttle, "brake": 0.0 if throttle else 1.0}
                await ws.send(json.dumps({"type": "input", "seq": seq, "t_client": seq * 16.7, **values}))
            clock.answered()
            if message["phase"] in ("ready", "done") and any(s["phase"] == "finished" for s in states):
                return states


def race_chased(server, pid: str, race: str, *, seed: int, throttle: float) -> tuple[dict, list[dict]]:
    """Make participant ``pid`` with one trial of ``race`` from ``seed``, give consent and race it
    straight at ``throttle`` on the session's lockstep clock (``server.use_lockstep_clocks()``
    first), its rows stored: (the creation answer, every state of the race)."""
    created = create(server, pid, race, seed=seed)
    assert created.status_code == 201, created.text
    token = give_consent(server.http, created.json()["token"])
    states = asyncio.run(race_once(f"{server.ws}?token={token}", lambda: server.session_clock(pid), throttle))
    server.state.store.flush()
    return created.json(), states


def start_layout(seed: int, chasers: int) -> tuple[float, list[tuple[float, float]]]:
    """The ego's x and each chaser's (x, y), worked out from the documented start rule: chaser i a
    gap U[gap_min, gap_max] behind the robot before it at y U[y_min, y_max], drawn d_1, y_1, d_2, ..."""
    s = Settings().start
    rng = np.random.default_rng(seed)
    x, out = s.ego_x, []
    for _ in range(chasers):
        x -= rng.uniform(s.gap_min, s.gap_max)
        out.append((x, rng.uniform(s.opponent_y_min, s.opponent_y_max)))
    return s.ego_x, out


def test_a_participant_races_with_a_simulated_chaser_and_every_robot_is_stored(live_server_factory):
    server = live_server_factory(settings_overrides=SHORT)
    server.use_lockstep_clocks()
    # the participant brakes and stays behind the level-1 chaser nearest the ego
    created, states = race_chased(server, "p01", "level1+human", seed=7, throttle=0.0)
    item = created["plan"]["trials"][0]
    assert item["race"] == "level1+human"

    ready = states[0]  # the countdown's first state shows the coming race's start
    ego_x, starts = start_layout(item["seed"], 2)
    assert [s["kind"] for s in ready["chasers"]] == ["level1", "human"] and ready["own_chaser"] == 1
    for drawn, (x, y) in zip(ready["chasers"], starts, strict=True):
        assert (drawn["x"], drawn["y"]) == pytest.approx((x, y), abs=1e-12)
    assert ready["ego"]["x"] == ego_x and ready["opponent"]["x"] == pytest.approx(starts[1][0], abs=1e-12)

    db = sqlite3.connect(server.config.db)
    db.row_factory = sqlite3.Row
    trial = db.execute("SELECT * FROM trials WHERE participant_id = 'p01'").fetchone()
    assert trial["status"] == "finished" and trial["opponent_kind"] == "level1+human"
    chasers = db.execute(
        "SELECT * FROM trial_chasers WHERE trial_id = ? ORDER BY chaser", [trial["id"]]
    ).fetchall()
    assert [(c["chaser"], c["kind"], c["participant_id"]) for c in chasers] == [
        (1, "level1", None),
        (2, "human", "p01"),
    ]
    ticks = db.execute("SELECT * FROM ticks WHERE trial_id = ? ORDER BY step", [trial["id"]]).fetchall()
    assert len(ticks) == trial["steps"] > 0
    robots = [json.loads(t["chasers"]) for t in ticks]
    assert all(len(r) == 2 and len(r[0]) == 10 for r in robots)
    # the participant's robot is chaser 2, and the ticks' opponent columns hold it
    for t, r in zip(ticks, robots, strict=True):
        assert r[1][:5] == [
            t["opponent_x"],
            t["opponent_y"],
            t["opponent_theta"],
            t["opponent_v"],
            t["opponent_w"],
        ]
        assert r[1][5] == t["wall_contact"]
        assert r[1][6:] == [t["steering"], t["throttle"], t["brake"], t["input_stale"]]  # its input
        assert r[0][6:] == [None] * 4  # a simulated chaser's: none
    # per chaser: got past when its x first exceeded the ego's (the stored positions), else blocked
    for number, chaser in enumerate(chasers):
        passed = [t["t"] for t, r in zip(ticks, robots, strict=True) if r[number][0] > t["ego_x"]]
        if trial["outcome"] in ("blocked", "overtaken"):
            assert chaser["outcome"] == ("passed" if passed else "blocked")
            assert chaser["passed_s"] == (pytest.approx(passed[0]) if passed else None)
        assert chaser["final_gap"] == pytest.approx(ticks[-1]["ego_x"] - robots[-1][number][0])
    assert trial["final_gap"] == pytest.approx(ticks[-1]["ego_x"] - ticks[-1]["opponent_x"])
    overtaken = any(c["outcome"] == "passed" for c in chasers)
    assert (
        trial["outcome"] in ("collision", "chaser_collision")
        or (trial["outcome"] == "overtaken") == overtaken
    )
    # braking from the start, the participant never got past the level-1 chaser ahead of them
    assert all(r[1][0] < r[0][0] for r in robots)
    assert chasers[1]["braked"] == 0
    # the participant's page got every robot of every step it was shown
    running = [s for s in states if s["phase"] == "running"]
    by_step = {round(t["t"], 6): r for t, r in zip(ticks, robots, strict=True)}
    shown = [s for s in running if round(s["t"], 6) in by_step]
    assert len(shown) >= len(ticks) - 1
    for s in shown:
        stored = by_step[round(s["t"], 6)]
        assert [(c["x"], c["y"]) for c in s["chasers"]] == [(r[0], r[1]) for r in stored]
        assert [c["v"] for c in s["motion"]["chasers"]] == [r[3] for r in stored]
    # the dashboard's replay draws the other chaser too, at every stored step, in orange
    with server.client() as http:
        response = http.get(f"/api/trials/{trial['id']}/replay.viser")
    assert response.status_code == 200, response.text
    recording = decode(response.content)
    other = [m["position"][:2] for _, m in recording.named("SetPositionMessage", "/race/others/0")]
    assert other == [list(starts[0]), *([r[0][0], r[0][1]] for r in robots)]
    boxes = {m["name"]: m["props"] for _, m in recording.messages if m["type"] == "BoxMessage"}
    assert boxes["/race/others/0"]["color"] == [235, 140, 0]
    # the export holds every chaser's row and state, and the dictionary says what they mean
    with server.client() as http:
        assert http.get("/api/export/trial_chasers.json").json() == [dict(c) for c in chasers]
        assert [t["chasers"] for t in http.get("/api/export/ticks.json").json()] == robots
        described = {(d["table"], d["column"]) for d in http.get("/api/export/data_dictionary.json").json()}
    new_columns = {("trial_chasers", c) for c in dict(chasers[0])} | {("ticks", "chasers")}
    assert new_columns | {("decisions", "threat"), ("decisions", "rivals")} <= described
    # the ego's decisions kept a belief and P_c per chaser
    decisions = db.execute("SELECT * FROM decisions WHERE trial_id = ?", [trial["id"]]).fetchall()
    assert decisions
    for d in decisions:
        rivals = json.loads(d["rivals"])
        assert len(rivals) == 2 and d["threat"] in (0, 1)
        assert all(sum(r["belief"]) == pytest.approx(1.0) for r in rivals)
        assert json.loads(d["belief"]) == pytest.approx(rivals[d["threat"]]["belief"])


@pytest.mark.parametrize(
    ("race", "message"),
    [
        ("human+level9", "unknown chaser 'level9'"),
        ("human+level1+level2+greedy", "at most 3 chasers, got 4"),
        ("level1+level2", "names 'human' exactly once, got 0"),
        ("human+human", "names 'human' exactly once, got 2"),
        ("human++level1", "an empty chaser name"),
    ],
)
def test_a_race_the_server_cannot_run_is_refused_with_its_reason(live_server, race, message):
    answer = create(live_server, "p01", race)
    assert answer.status_code == 422
    assert message in answer.json()["detail"] and "Traceback" not in answer.text
    with live_server.client() as http:
        assert http.get("/api/participants/p01").status_code == 404  # nothing stored


def test_a_server_whose_participant_sub_steps_refuses_several_chasers(live_server_factory):
    server = live_server_factory(settings_overrides=["trial.human_substeps=4"])
    answer = create(server, "p01", "human+level1")
    assert answer.status_code == 422
    assert "trial.human_substeps = 4" in answer.json()["detail"]
    assert create(server, "p02", "human").status_code == 201  # the two-robot race still sub-steps


def test_the_chaser_that_hits_the_ego_is_marked_and_the_others_not(live_server_factory):
    # a slow ego: the level-0 chaser nearest it runs into it while the participant brakes behind
    server = live_server_factory(settings_overrides=[*SHORT, "ego.v_max=0.3"])
    server.use_lockstep_clocks()
    race_chased(server, "p01", "level0+human", seed=0, throttle=0.0)
    db = sqlite3.connect(server.config.db)
    trial_id, outcome, steps = db.execute("SELECT id, outcome, steps FROM trials").fetchone()
    assert outcome == "collision"
    assert db.execute("SELECT chaser, outcome FROM trial_chasers ORDER BY chaser").fetchall() == [
        (1, "collision"),
        (2, "blocked"),
    ]
    ego_x, ego_y, robots = db.execute(
        "SELECT ego_x, ego_y, chasers FROM ticks WHERE trial_id = ? AND step = ?", [trial_id, steps - 1]
    ).fetchone()
    reach = Settings().track.robot_size * 2**0.5  # two squares farther apart than this cannot overlap
    distances = [float(np.hypot(r[0] - ego_x, r[1] - ego_y)) for r in json.loads(robots)]
    assert distances[0] < reach < distances[1]


def test_replay_of_a_chased_race_races_the_same_chasers_again(live_server_factory):
    server = live_server_factory(settings_overrides=SHORT)
    server.use_lockstep_clocks()
    # full throttle from the start: the participant leads the level-1 chaser behind
    race_chased(server, "p01", "human+level1", seed=3, throttle=1.0)
    db = sqlite3.connect(server.config.db)
    trial_id, outcome, time_s = db.execute("SELECT id, outcome, time_s FROM trials").fetchone()
    stored = db.execute(
        "SELECT outcome, passed_s, final_gap, braked FROM trial_chasers WHERE trial_id = ? ORDER BY chaser",
        [trial_id],
    ).fetchall()
    # the same controller, the stored inputs and the same simulated chaser: the same race again
    replayed = replay(server.config.db, trial_id, "mixed")
    assert replayed["outcome"] == outcome and replayed["time_s"] == pytest.approx(time_s, abs=1e-6)
    assert [c["kind"] for c in replayed["chasers"]] == ["scripted", "level1"]
    assert [(c["outcome"], c["passed_s"], c["braked"]) for c in replayed["chasers"]] == [
        (o, None if p is None else pytest.approx(p, abs=1e-6), b) for o, p, _, b in stored
    ]

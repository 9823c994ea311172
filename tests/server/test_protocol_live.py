"""A protocol file through a real server: plans from it, instruction screens between blocks,
frozen at the first trial, a new version for a changed file, pilots out of the results."""

from __future__ import annotations

import asyncio
import hashlib
import json
import sqlite3
import subprocess
import sys
from pathlib import Path

import httpx

from app.study.versions import frozen_protocols
from tests.support.driver import SHORT_TRIALS
from tests.support.live import LiveServer, free_port, give_consent, server_config
from tests.support.protocol_driver import run_study

ROOT = Path(__file__).resolve().parents[2]

BLOCKED = """
name: two blocks
controllers: [conventional, mixed]
order: blocked
trials_per_controller: 1
practice: 0
instructions:
  start: "# Welcome\\n\\nYou race **{trials}** times.<script>alert(1)</script>"
  before_block: "## Block {block} of {blocks}\\n\\n{trials} race(s) in this block."
  end: "That was the last race."
primary_outcome: clean
"""


def protocol_file(tmp_path: Path, text: str = BLOCKED, name: str = "study.yaml") -> Path:
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return path


def rows(db: Path, sql: str, params=()) -> list[dict]:
    conn = sqlite3.connect(db)
    conn.row_factory = sqlite3.Row
    try:
        return [dict(r) for r in conn.execute(sql, params)]
    finally:
        conn.close()


def test_a_blocked_protocol_with_instruction_screens_runs_to_the_end(tmp_path):
    config = server_config(tmp_path, settings_overrides=SHORT_TRIALS, protocol=protocol_file(tmp_path))
    with LiveServer(config) as server, server.client() as http:
        refused = http.post("/api/participants", json={"id": "p1", "practice": 3})
        assert refused.status_code == 422 and "leave out practice" in refused.text
        created = http.post("/api/participants", json={"id": "p0"})
        assert created.status_code == 201, created.text
        plan = created.json()["plan"]
        assert plan["protocol_version"] == 1
        assert [(t["controller"], t["block"], t["practice"]) for t in plan["trials"]] == [
            ("conventional", 0, False),
            ("mixed", 1, False),
        ]
        assert plan["design"]["blocks"] == ["conventional", "mixed"]
        info = http.get("/api/dashboard/server").json()["protocol"]
        assert (info["version"], info["frozen_at"]) == (1, None)
        token = give_consent(server.http, created.json()["token"])
        me = httpx.get(f"{server.http}/api/me/setup", headers={"Authorization": f"Bearer {token}"}).json()
        assert me["instructions"] == "start"
        log = asyncio.run(run_study(server.http, token))
        server.state.store.flush()
        db = config.db
        started = rows(db, "SELECT started_at FROM trials WHERE participant_id = 'p0' ORDER BY id")
        frozen = http.get("/api/dashboard/server").json()["protocol"]["frozen_at"]
        results = http.get("/api/results").json()
    assert [p for p in log.phases if p[0] == "instructions"] == [
        ("instructions", "start"),
        ("instructions", "block-0"),
        ("instructions", "block-1"),
        ("instructions", "end"),
    ]
    assert log.phases[-1] == ("done", None) and len(log.outcomes) == 2
    # the screens: placeholders filled in, Markdown rendered, raw HTML shown as text (never run)
    assert log.screens["start"] == (
        "<h1>Welcome</h1>\n<p>You race <strong>2</strong> times.&lt;script&gt;alert(1)&lt;/script&gt;</p>\n"
    )
    assert log.screens["block-1"] == "<h2>Block 2 of 2</h2>\n<p>1 race(s) in this block.</p>\n"
    views = rows(
        db, "SELECT screen, protocol_version, shown_at, continued_at FROM instruction_views ORDER BY shown_at"
    )
    assert [v["screen"] for v in views] == ["start", "block-0", "block-1", "end"]
    assert all(v["protocol_version"] == 1 and v["continued_at"] >= v["shown_at"] for v in views)
    assert frozen == started[0]["started_at"]  # frozen by the first trial, in its transaction
    assert results["protocol"]["primary_outcome"] == "clean"
    assert results["protocol"]["comparison"] == ["conventional", "mixed"]
    assert (
        results["protocol"]["sha256"]
        == hashlib.sha256(
            rows(db, "SELECT text FROM protocols WHERE version = 1")[0]["text"].encode()
        ).hexdigest()
    )


def test_a_screen_not_due_is_refused_and_a_reload_resumes_on_the_due_one(tmp_path):
    config = server_config(tmp_path, settings_overrides=SHORT_TRIALS, protocol=protocol_file(tmp_path))
    with LiveServer(config) as server, server.client() as http:
        token = give_consent(server.http, http.post("/api/participants", json={"id": "p0"}).json()["token"])
        me = httpx.Client(base_url=server.http, headers={"Authorization": f"Bearer {token}"})
        assert me.post("/api/me/instructions/block-0/continue").status_code == 409  # start comes first
        assert me.post("/api/me/instructions/evil/continue").status_code == 422
        assert me.get("/api/me/instructions").json()["screen"] == "start"
        assert me.get("/api/me/instructions").json()["screen"] == "start"  # again: the same screen
        after = me.post("/api/me/instructions/start/continue").json()
        assert after["screen"] == "block-0" and after["block"] == 0 and after["blocks"] == 2
        assert me.get("/api/me/setup").json()["instructions"] == "block-0"
        me.close()


def test_a_changed_protocol_after_the_first_trial_is_a_new_version(tmp_path):
    path = protocol_file(tmp_path)
    config = server_config(tmp_path, settings_overrides=SHORT_TRIALS, protocol=path)
    with LiveServer(config) as server, server.client() as http:
        token = give_consent(server.http, http.post("/api/participants", json={"id": "p0"}).json()["token"])
        asyncio.run(run_study(server.http, token))
    (first,) = rows(config.db, "SELECT * FROM protocols")
    assert first["frozen_at"] is not None
    (frozen,) = frozen_protocols(config.db)  # the report's function
    assert frozen == {**first, "participants": ["p0"]}
    path.write_text(BLOCKED.replace("primary_outcome: clean", "primary_outcome: blocking"), encoding="utf-8")
    again = server_config(tmp_path, settings_overrides=SHORT_TRIALS, protocol=path, db=config.db)
    with LiveServer(again) as server:
        server.token = server.state.store.reset_experimenter_token()  # shown only at the first start
        http = server.client()
        answer = http.post("/api/participants", json={"id": "p1"})
        assert answer.status_code == 201, answer.text
        created = answer.json()
        versions = http.get("/api/protocols").json()
        http.close()
    old, new = rows(config.db, "SELECT * FROM protocols ORDER BY version")
    assert old == first  # the frozen version is untouched
    assert (new["version"], new["frozen_at"]) == (2, None)
    assert json.loads(new["text"])["primary_outcome"] == "blocking"
    for version in (old, new):  # the stored hash is the SHA-256 of the stored canonical text
        assert version["sha256"] == hashlib.sha256(version["text"].encode("utf-8")).hexdigest()
    assert created["plan"]["protocol_version"] == 2
    assert [(v["version"], v["participants"]) for v in versions] == [(1, ["p0"]), (2, ["p1"])]
    plans = rows(config.db, "SELECT participant_id, protocol_version FROM plans ORDER BY participant_id")
    assert plans == [
        {"participant_id": "p0", "protocol_version": 1},
        {"participant_id": "p1", "protocol_version": 2},
    ]
    # the first file again: its version, not a third
    path.write_text(BLOCKED, encoding="utf-8")
    with LiveServer(server_config(tmp_path, protocol=path, db=config.db)) as server:
        assert server.state.protocol_version["version"] == 1
    assert len(rows(config.db, "SELECT version FROM protocols")) == 2


def test_serve_with_a_bad_protocol_file_exits_2_with_one_line(tmp_path):
    path = protocol_file(tmp_path, "controllers: [mixed, fancy]\n")
    done = subprocess.run(
        [sys.executable, "-m", "app.cli", "serve", "--no-viser", "--port", str(free_port())]
        + ["--db", str(tmp_path / "r.db"), "--protocol", str(path)],
        capture_output=True,
        text=True,
        cwd=ROOT,
        timeout=120,
    )
    assert done.returncode == 2
    assert f"protocol file {path}: controllers.1: Input should be" in done.stderr
    assert "Traceback" not in done.stderr and len(done.stderr.strip().splitlines()) == 1, done.stderr
    assert not (tmp_path / "r.db").exists()  # refused before anything was opened

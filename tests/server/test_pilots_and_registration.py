"""Pilot participants (out of the results and racelab analyse unless asked) and the
self-registration link (/join/STUDY_CODE?pid=...: off by default, capped, one participant per id)."""

from __future__ import annotations

import json
import re
import sqlite3

import httpx

from app.storage.store import Store
from app.study.plans import make_plan
from tests.support.cli import racelab
from tests.support.live import LiveServer, server_config


def finished_study(path) -> None:
    """p0 and p1 block every mixed trial and no conventional one; the pilot the other way round."""
    with Store(path) as store:
        for number, person in enumerate(("p0", "p1", "pilot1")):
            plan = make_plan(number, practice=0, trials_per_controller=2, seed=number)
            store.create_participant(person, plan=plan, pilot=person.startswith("pilot"))
            for item in plan["trials"]:
                trial_id = store.start_trial(
                    participant_id=person,
                    plan_index=item["index"],
                    practice=False,
                    controller=item["controller"],
                    opponent_kind="human",
                    seed=item["seed"],
                    settings={},
                    code_version="test",
                    input_source="browser",
                )
                blocked = (item["controller"] == "mixed") != person.startswith("pilot")
                store.finish_trial(
                    trial_id,
                    outcome="blocked" if blocked else "overtaken",
                    time_s=20.0,
                    final_gap=1.0,
                    lateness=None,
                    input_health=None,
                    mpc=None,
                )
        store.flush()


def mixed_blocking(data: dict) -> float:
    (pooled,) = [g for g in data["groups"] if g["opponent"] == "human" and g["participant_id"] is None]
    (mixed,) = [c for c in pooled["cells"] if c["controller"] == "mixed"]
    return mixed["rates"]["blocking"]["rate"]


def test_pilots_are_left_out_of_the_results_and_the_analysis_unless_asked(tmp_path, capsys):
    finished_study(tmp_path / "racelab.db")
    with LiveServer(server_config(tmp_path)) as server:
        server.token = server.state.store.reset_experimenter_token()
        with server.client() as http:
            listed = {p["id"]: p["pilot"] for p in http.get("/api/participants").json()}
            without = http.get("/api/results").json()
            with_pilots = http.get("/api/results", params={"include_pilots": 1}).json()
    assert listed == {"p0": False, "p1": False, "pilot1": True}
    assert without["excluded"]["pilot"] == {
        "participants": ["pilot1"],
        "trials": 4,
        "reason": "pilot participant",
    }
    assert {r["participant_id"] for r in without["per_participant"]} == {"p0", "p1"}
    assert mixed_blocking(without) == 1.0  # 4 of 4 mixed trials of p0, p1 blocked
    assert mixed_blocking(with_pilots) == 4 / 6  # and the pilot's 2 were not
    assert with_pilots["excluded"]["pilot"]["participants"] == []
    code, out, err = racelab(capsys, "analyse", "--db", str(tmp_path / "racelab.db"), "--json")
    assert code == 0, err
    report = json.loads(out)
    assert report["participants"] == ["p0", "p1"] and report["excluded"]["pilot"]["trials"] == 4
    code, out, _ = racelab(capsys, "analyse", "--db", str(tmp_path / "racelab.db"), "--include-pilots")
    assert code == 0 and out.splitlines()[0].startswith(f"{tmp_path / 'racelab.db'}: 3 human participant(s)")


def test_a_pilot_is_flagged_in_the_form_and_can_be_unflagged(tmp_path):
    with LiveServer(server_config(tmp_path)) as server, server.client() as http:
        assert http.post("/api/participants", json={"id": "t1", "pilot": True}).status_code == 201
        assert http.get("/api/participants/t1").json()["pilot"] is True
        assert http.patch("/api/participants/t1", json={"pilot": False}).json()["pilot"] is False
        assert http.post("/api/participants", json={"id": "t2", "pilot": "yes"}).status_code == 422


REGISTERING = """
controllers: [conventional, mixed]
order: blocked
trials_per_controller: 2
practice: 1
self_registration: {enabled: true, study_code: spring-26, cap: 2}
"""


def credential_of(answer: httpx.Response) -> str:
    assert answer.status_code == 303, answer.text
    match = re.fullmatch(r"/join\?token=([A-Za-z0-9_-]+)", answer.headers["location"])
    assert match, answer.headers["location"]
    return match.group(1)


def test_self_registration_makes_resumes_and_caps(tmp_path):
    path = tmp_path / "study.yaml"
    path.write_text(REGISTERING, encoding="utf-8")
    config = server_config(tmp_path, protocol=path)
    with LiveServer(config) as server, server.client() as http:
        join = httpx.Client(base_url=server.http, follow_redirects=False)
        first = credential_of(join.get("/join/spring-26", params={"pid": "PROLIFIC_5f3a"}))
        setup = join.get("/api/me/setup", headers={"Authorization": f"Bearer {first}"}).json()
        assert setup["id"] == "PROLIFIC_5f3a" and setup["trials"] == 6  # 2 blocks of 1 practice + 2
        again = credential_of(join.get("/join/spring-26", params={"pid": "PROLIFIC_5f3a"}))
        assert again != first
        assert (
            join.get("/api/me/setup", headers={"Authorization": f"Bearer {again}"}).json()["id"]
            == "PROLIFIC_5f3a"
        )
        followed = join.get("/join/spring-26", params={"pid": "PROLIFIC_5f3a"}, follow_redirects=True)
        assert followed.status_code == 200 and "screen-consent" in followed.text  # the participant page
        credential_of(join.get("/join/spring-26", params={"pid": "second"}))
        full = join.get("/join/spring-26", params={"pid": "third"})
        assert full.status_code == 403 and "This study is full" in full.text
        for bad in ("a b", "x" * 65, "sim", ""):
            answer = join.get("/join/spring-26", params={"pid": bad})
            assert answer.status_code == 400 and "participant id" in answer.text, bad
        assert join.get("/join/spring-26").status_code == 400
        assert join.get("/join/other-code", params={"pid": "p9"}).status_code == 404
        http.post("/api/participants", json={"id": "made_here"})
        taken = join.get("/join/spring-26", params={"pid": "made_here"})
        assert taken.status_code == 409 and "registered another way" in taken.text
        people = {p["id"]: p for p in http.get("/api/participants").json()}
        join.close()
    assert people["PROLIFIC_5f3a"]["registered_via"] == "spring-26"
    assert people["PROLIFIC_5f3a"]["plan"]["protocol_version"] == 1
    assert "third" not in people and people["made_here"]["registered_via"] is None
    conn = sqlite3.connect(config.db)
    try:
        (count,) = conn.execute("SELECT count(*) FROM participants WHERE id = 'PROLIFIC_5f3a'").fetchone()
    finally:
        conn.close()
    assert count == 1


def test_self_registration_is_off_by_default(tmp_path):
    with LiveServer(server_config(tmp_path)) as server:
        answer = httpx.get(f"{server.http}/join/spring-26", params={"pid": "p1"})
        assert answer.status_code == 404 and "This study link is not open" in answer.text
    path = tmp_path / "study.yaml"
    path.write_text("controllers: [conventional, mixed]\nself_registration: {study_code: spring-26}\n")
    with LiveServer(server_config(tmp_path, protocol=path, db=tmp_path / "b.db")) as server:
        assert httpx.get(f"{server.http}/join/spring-26", params={"pid": "p1"}).status_code == 404

"""Plans with the safe controller: rotated across participants, the same seeds for every controller,
chosen by the experimenter through the real server."""

from __future__ import annotations

from collections import Counter

from app.study.plans import make_plan
from tests.support.driver import SHORT_TRIALS, ScriptedParticipant
from tests.support.live import LiveServer, give_consent, server_config

THREE = ("conventional", "mixed", "safe")


def test_three_controllers_rotate_and_share_their_seeds():
    firsts = [
        make_plan(n, practice=1, trials_per_controller=4, seed=9, controllers=THREE)["first"]
        for n in range(6)
    ]
    assert firsts == [*THREE, *THREE]
    plan = make_plan(1, practice=3, trials_per_controller=4, seed=9, controllers=THREE)
    measured = [t for t in plan["trials"] if not t["practice"]]
    assert [t["controller"] for t in measured[:3]] == ["mixed", "safe", "conventional"]
    assert Counter(t["controller"] for t in measured) == {c: 4 for c in THREE}
    seeds = {c: sorted(t["seed"] for t in measured if t["controller"] == c) for c in THREE}
    assert seeds["conventional"] == seeds["mixed"] == seeds["safe"]  # paired
    assert [t["controller"] for t in plan["trials"] if t["practice"]] == ["mixed", "safe", "conventional"]


def test_the_default_plan_is_the_papers_two_controllers():
    plan = make_plan(0, practice=0, trials_per_controller=2, seed=0)
    assert {t["controller"] for t in plan["trials"]} == {"conventional", "mixed"} and plan[
        "first"
    ] == "conventional"


def test_an_experimenter_picks_the_controllers_a_participant_races(tmp_path):
    # through the real server: chosen, validated, stored, listed, and raced by a scripted participant
    config = server_config(tmp_path, settings_overrides=SHORT_TRIALS)
    with LiveServer(config) as server, server.client() as http:
        info = http.get("/api/dashboard/server").json()
        assert info["controllers"] == ["conventional", "mixed", "safe"]
        assert info["default_controllers"] == ["conventional", "mixed"]
        for bad, named in ((["mixed", "fancy"], "fancy"), (["safe", "safe"], "once"), ([], "")):
            answer = http.post("/api/participants", json={"id": "bad", "controllers": bad})
            assert answer.status_code == 422 and named in answer.text
        assert http.get("/api/participants/bad").status_code == 404  # nothing stored
        created = http.post(
            "/api/participants",
            json={"id": "p07", "practice": 0, "trials_per_controller": 1, "controllers": ["safe", "mixed"]},
        )
        assert created.status_code == 201, created.text
        stored = http.get("/api/participants/p07").json()["plan"]
        assert [t["controller"] for t in stored["trials"]] == ["safe", "mixed"]  # participant 0: as given
        assert stored["trials"][0]["seed"] == stored["trials"][1]["seed"]  # paired
        token = give_consent(server.http, created.json()["token"])
        ScriptedParticipant(f"{server.ws}?token={token}", trials=1, wait_for_go=False).start().join()
        server.state.store.flush()
        (trial,) = http.get("/api/trials", params={"participant_id": "p07"}).json()
        assert (trial["controller"], trial["status"]) == ("safe", "finished")
        assert trial["outcome"] in ("blocked", "collision", "overtaken")

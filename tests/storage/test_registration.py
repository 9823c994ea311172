"""Self-registration in the store: one participant per id however many visits race, and the cap
held when many register at once."""

from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor

import pytest

from app.storage.store import RegistrationFull, RegistrationRefused, Store
from app.study.plans import make_plan


def plan(number: int) -> dict:
    return make_plan(number, practice=0, trials_per_controller=1, seed=number)


def test_parallel_visits_of_one_id_make_one_participant(tmp_path):
    with Store(tmp_path / "r.db") as store, ThreadPoolExecutor(8) as pool:
        answers = list(
            pool.map(
                lambda _: store.register_participant("P1", study_code="code", cap=3, plan=plan), range(16)
            )
        )
        assert sum(created for _, created in answers) == 1
        assert len({credential for credential, _ in answers}) == 16  # each visit its own credential
        assert all(store.participant_for_token(c)["id"] == "P1" for c, _ in answers)
        assert [p["id"] for p in store.list_participants()] == ["P1"]


def test_the_cap_holds_under_parallel_registrations(tmp_path):
    def register(n: int) -> str:
        try:
            store.register_participant(f"p{n}", study_code="code", cap=5, plan=plan)
            return "made"
        except RegistrationFull:
            return "full"

    with Store(tmp_path / "r.db") as store:
        store.create_participant("lab1", plan=plan(0))  # made by the experimenter: not counted
        with ThreadPoolExecutor(8) as pool:
            outcomes = list(pool.map(register, range(20)))
        assert outcomes.count("made") == 5 and outcomes.count("full") == 15
        assert len(store.list_participants()) == 6
        with pytest.raises(RegistrationRefused, match="this link did not register"):
            store.register_participant("lab1", study_code="code", cap=50, plan=plan)
        numbers = sorted(p["plan"]["seed"] for p in store.list_participants() if p["id"] != "lab1")
        assert numbers == [1, 2, 3, 4, 5]  # distinct participant numbers, after lab1's 0

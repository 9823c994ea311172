"""Pairing ids between a participant's page and a Viser client: issue, claim, release, expiry."""

from __future__ import annotations

from app.viz.pairing import MAX_PAIRINGS_PER_PARTICIPANT, Pairings, pairing_id_from_path


class Clock:
    """A clock the test moves by hand [s]."""

    def __init__(self) -> None:
        self.now = 100.0

    def __call__(self) -> float:
        return self.now


def test_the_pairing_id_comes_from_the_websocket_path():
    pid = "A" * 16
    assert pairing_id_from_path(f"/pair/{pid}") == pid
    assert pairing_id_from_path(f"/pair/{pid}/") == pid
    assert pairing_id_from_path(f"/pair/{pid}?x=1") == pid
    for bad in (
        None,
        "",
        "/",
        f"/pairs/{pid}",
        "/pair/short",
        f"/pair/{pid}/more",
        "/pair/" + "é" * 20,
        "/pair/" + "a" * 65,
    ):
        assert pairing_id_from_path(bad) is None, bad


def test_an_id_names_its_participant_until_it_expires_unused():
    clock = Clock()
    pairings = Pairings(ttl_s=60.0, clock=clock)
    first = pairings.issue("p1")
    assert pairing_id_from_path(f"/pair/{first}") == first  # ids fit the path pattern
    assert pairings.claim("unknown-id-unknown-id", 1) is None
    assert pairings.claim(None, 1) is None
    clock.now += 60.5
    assert pairings.claim(first, 1) is None  # 60 s unused: expired
    second = pairings.issue("p1")
    assert second != first
    clock.now += 59.0
    assert pairings.claim(second, 1) == "p1"


def test_an_id_in_use_stays_valid_and_lasts_ttl_after_its_last_client_left():
    clock = Clock()
    pairings = Pairings(ttl_s=60.0, clock=clock)
    pid = pairings.issue("p2")
    assert pairings.claim(pid, 7) == "p2"
    clock.now += 3600.0  # an hour in use
    assert pairings.claim(pid, 8) == "p2"  # e.g. a second tab, or Viser reconnecting
    pairings.release(7)
    clock.now += 3600.0
    assert pairings.claim(pid, 9) == "p2"  # client 8 still holds it
    pairings.release(8)
    pairings.release(9)
    clock.now += 59.0
    assert pairings.claim(pid, 10) == "p2"  # within 60 s of the last release
    pairings.release(10)
    clock.now += 61.0
    assert pairings.claim(pid, 11) is None


def test_a_participant_keeps_only_a_few_unused_ids():
    clock = Clock()
    pairings = Pairings(ttl_s=60.0, clock=clock)
    ids = []
    for _ in range(MAX_PAIRINGS_PER_PARTICIPANT + 3):
        ids.append(pairings.issue("p3"))
        clock.now += 1.0
    other = pairings.issue("p4")
    assert len(pairings) == MAX_PAIRINGS_PER_PARTICIPANT + 1
    assert all(pairings.claim(old, 1) is None for old in ids[:3])  # the oldest were forgotten
    assert pairings.claim(ids[-1], 2) == "p3" and pairings.claim(other, 3) == "p4"
    clock.now += 61.0
    pairings.issue("p5")  # issuing prunes the expired ones, but not those in use
    assert len(pairings) == 3

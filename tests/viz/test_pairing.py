"""Pairing ids between a participant's page (or the experimenter's observer) and a Viser client:
issue, claim, release, expiry; and the path the proxy opens on the Viser process."""

from __future__ import annotations

import pytest

from app.viz.pairing import (
    MAX_PAIRINGS_PER_PARTICIPANT,
    PAIRING_ID,
    Pairings,
    client_from_path,
    client_path,
)

SECRET = "s" * 43


class Clock:
    """A clock the test moves by hand [s]."""

    def __init__(self) -> None:
        self.now = 100.0

    def __call__(self) -> float:
        return self.now


def test_the_viser_process_trusts_only_a_path_with_its_secret():
    assert client_path(SECRET, "observer", "p 1/x") == f"/client/{SECRET}/observer/p%201%2Fx"
    assert client_from_path(f"/client/{SECRET}/observer/p%201%2Fx", SECRET) == ("observer", "p 1/x")
    assert client_from_path(f"/client/{SECRET}/participant/obs01?x=1", SECRET) == ("participant", "obs01")
    other = "t" * 43
    for bad in (
        None,
        "",
        "/",
        "/pair/" + "A" * 24,  # the old direct path: no longer a way in
        f"/client/{other}/participant/obs01",  # another secret
        f"/client/{SECRET}/admin/obs01",  # no such role
        f"/client/{SECRET[:20]}/participant/obs01",  # too short to be a secret
        f"/client/{SECRET}/participant/",
        f"/client/{SECRET}/participant/a/b",
    ):
        assert client_from_path(bad, SECRET) is None, bad


def test_an_unknown_role_is_refused():
    with pytest.raises(ValueError, match="role must be one of participant, observer"):
        Pairings().issue("p1", "admin")


def test_an_observer_id_is_used_once_and_expires_unused():
    clock = Clock()
    pairings = Pairings(ttl_s=600.0, observer_ttl_s=60.0, clock=clock)
    first = pairings.issue("p1", "observer")
    assert pairings.claim(first, 1) == "p1"
    assert pairings.claim(first, 2) is None  # a second connection, even while the first holds it
    pairings.release(1)
    assert pairings.claim(first, 3) is None and len(pairings) == 0  # gone once its client left
    unused = pairings.issue("p1", "observer")
    clock.now += 60.5
    assert pairings.claim(unused, 4) is None  # 60 s unused: expired (a participant's lasts 600 s)
    participant = pairings.issue("p1")
    clock.now += 599.0
    assert pairings.claim(participant, 5) == "p1"


def test_an_id_names_its_participant_until_it_expires_unused():
    clock = Clock()
    pairings = Pairings(ttl_s=60.0, clock=clock)
    first = pairings.issue("p1")
    assert PAIRING_ID.match(first)  # ids fit the proxy's path pattern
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

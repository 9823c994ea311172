"""Tokens: the experimenter's made once, every token hashed at rest, compared by hash."""

from __future__ import annotations

import hashlib

from hypothesis import given, settings
from hypothesis import strategies as st

from app.storage.store import Store
from app.storage.tokens import hash_token, hashes_match, new_token


def _file_bytes(store: Store) -> bytes:
    store.flush()
    paths = [store.path, store.path.with_name(store.path.name + "-wal")]
    return b"".join(p.read_bytes() for p in paths if p.exists())


def test_experimenter_token_is_made_once(db_path):
    with Store(db_path) as store:
        token = store.ensure_experimenter_token()
        assert isinstance(token, str) and len(token) >= 43
        assert store.ensure_experimenter_token() is None
    with Store(db_path) as store:
        assert store.ensure_experimenter_token() is None
        assert store.check_experimenter_token(token)


def test_experimenter_token_check(store):
    token = store.ensure_experimenter_token()
    assert store.check_experimenter_token(token)
    assert not store.check_experimenter_token(token[:-1])
    assert not store.check_experimenter_token(token + "x")
    assert not store.check_experimenter_token("")
    assert not store.check_experimenter_token(hash_token(token))  # the stored hash is no password


def test_no_experimenter_token_accepts_nothing(store):
    assert not store.check_experimenter_token("")
    assert not store.check_experimenter_token(new_token())


def test_reset_replaces_the_experimenter_token(store):
    old = store.ensure_experimenter_token()
    new = store.reset_experimenter_token()
    assert new != old
    assert store.check_experimenter_token(new)
    assert not store.check_experimenter_token(old)


def test_tokens_are_hashed_at_rest(store, plan):
    experimenter = store.ensure_experimenter_token()
    participant = store.create_participant("P01", plan=plan)
    data = _file_bytes(store)
    for token in (experimenter, participant):
        assert token.encode() not in data
        assert hashlib.sha256(token.encode()).hexdigest().encode() in data


def test_participant_token_reaches_its_own_participant_only(store, plan):
    a = store.create_participant("alice", plan=plan)
    b = store.create_participant("bob", plan=plan)
    assert a != b
    assert store.participant_for_token(a)["id"] == "alice"
    assert store.participant_for_token(b)["id"] == "bob"
    assert store.participant_for_token(a[:-2]) is None
    assert store.participant_for_token("") is None
    assert "token_hash" not in store.participant_for_token(a)
    experimenter = store.ensure_experimenter_token()
    assert store.participant_for_token(experimenter) is None
    assert not store.check_experimenter_token(a)


def test_deleted_participant_token_stops_working(store, plan):
    token = store.create_participant("gone", plan=plan)
    assert store.delete_participant("gone").result() is True
    assert store.participant_for_token(token) is None


@settings(max_examples=50, deadline=None)
@given(st.text(max_size=60))
def test_only_the_token_matches_its_hash(text):
    token = "fixed-token-for-the-property"
    assert hashes_match(hash_token(token), text) == (text == token)

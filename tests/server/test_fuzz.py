"""Hypothesis-generated socket messages: each gets exactly the answer an independent oracle expects.

The oracle below restates the protocol from app/server/README.md (the socket protocol), not from
the code: a message is valid when it is a JSON object of at most 1024 bytes whose type is input,
start or ping, with exactly that type's keys, and (for input) finite numbers in range and an
optional ``raw`` of at most 16 axes in [-1, 1], 32 buttons in [0, 1] and 8 key names. A ping is
answered by a pong, every rejected message by one error.
"""

from __future__ import annotations

import json
import math
import sqlite3
import time

import pytest
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st

from tests.support.live import LiveServer, give_consent, server_config
from tests.support.sockets import connect

INPUT_KEYS = {"type", "seq", "t_client", "steering", "throttle", "brake"}
OK_INPUT = {"type": "input", "seq": 3, "t_client": 1.5, "steering": -1, "throttle": 0.5, "brake": 0}
RANGES = {"steering": (-1.0, 1.0), "throttle": (0.0, 1.0), "brake": (0.0, 1.0)}


def is_number(value) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(value)


def expected_valid(text: str) -> bool:
    """The protocol's rule, written independently of app.live.protocol."""
    if len(text.encode()) > 1024:
        return False
    try:
        data = json.loads(text, parse_constant=lambda name: float("nan"))
    except ValueError:
        return False
    if not isinstance(data, dict) or data.get("type") not in ("input", "start", "ping"):
        return False
    if data["type"] in ("start", "ping"):
        return set(data) == {"type"}
    if "raw" in data and not expected_raw(data.pop("raw")):
        return False
    if set(data) != INPUT_KEYS:
        return False
    seq, t_client = data["seq"], data["t_client"]
    if not (isinstance(seq, int) and not isinstance(seq, bool) and 0 <= seq <= 2**53):
        return False
    if not (is_number(t_client) and t_client >= 0):
        return False
    return all(is_number(data[k]) and lo <= data[k] <= hi for k, (lo, hi) in RANGES.items())


def expected_raw(raw) -> bool:
    """The raw device values' rule: null, or an object with optional axes, buttons and keys."""
    if raw is None:
        return True
    if not isinstance(raw, dict) or not set(raw) <= {"axes", "buttons", "keys"}:
        return False
    limits = {"axes": (16, -1.0, 1.0), "buttons": (32, 0.0, 1.0)}
    for name, (most, lo, hi) in limits.items():
        values = raw.get(name)
        if values is not None and not (
            isinstance(values, list)
            and len(values) <= most
            and all(is_number(v) and lo <= v <= hi for v in values)
        ):
            return False
    keys = raw.get("keys")
    return keys is None or (
        isinstance(keys, list)
        and len(keys) <= 8
        and all(k in ("left", "right", "throttle", "brake") for k in keys)
    )


numbers = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.floats(-1.5, 1.5),
    st.integers(-3, 3),
    st.integers(-(2**60), 2**60),
    st.booleans(),
    st.none(),
    st.text(max_size=5),
)
input_like = st.fixed_dictionaries(
    {"type": st.sampled_from(["input", "start", "ping", "Input", "warp", ""])},
    optional={
        "seq": st.one_of(st.integers(0, 2**53 + 5), numbers),
        "t_client": st.one_of(st.floats(0, 1e7), numbers),
        "steering": numbers,
        "throttle": numbers,
        "brake": numbers,
        "extra": numbers,
    },
)
raw_values = st.one_of(
    st.none(),
    numbers,
    st.fixed_dictionaries(
        {},
        optional={
            "axes": st.lists(st.one_of(st.floats(-1, 1), numbers), max_size=18),
            "buttons": st.lists(st.one_of(st.floats(0, 1), numbers), max_size=34),
            "keys": st.lists(st.sampled_from(["left", "right", "throttle", "brake", "up", ""]), max_size=9),
            "mouse": numbers,
        },
    ),
)

valid_input = st.fixed_dictionaries(
    {
        "type": st.just("input"),
        "seq": st.integers(0, 2**53),
        "t_client": st.floats(0, 1e7),
        "steering": st.floats(-1, 1),
        "throttle": st.floats(0, 1),
        "brake": st.floats(0, 1),
    }
)


@st.composite
def one_field_wrong(draw) -> dict:
    """A valid input message with one key changed, dropped or added: the boundary cases."""
    message = dict(draw(valid_input))
    key = draw(st.sampled_from([*sorted(INPUT_KEYS - {"type"}), "extra", "raw"]))
    action = draw(st.sampled_from(["change", "drop"]))
    if key == "raw":
        message["raw"] = draw(raw_values)
    elif action == "drop" and key in message:
        del message[key]
    else:
        message[key] = draw(numbers)
    return message


def dumps(value) -> str:
    return json.dumps(value)  # NaN and Infinity come out as the bare constants JSON forbids


messages = st.one_of(
    valid_input.map(dumps),
    one_field_wrong().map(dumps),
    one_field_wrong().map(dumps),
    input_like.map(dumps),
    st.lists(numbers, max_size=3).map(dumps),
    st.text(max_size=60),
    st.text(min_size=1020, max_size=1100),
    st.dictionaries(st.text(max_size=8), numbers, max_size=4).map(dumps),
)


@pytest.fixture(scope="module")
def server(tmp_path_factory):
    with LiveServer(server_config(tmp_path_factory.mktemp("fuzz"))) as live:
        with live.client() as http:
            token = http.post(
                "/api/participants", json={"id": "fuzz", "practice": 0, "trials_per_controller": 1}
            ).json()["token"]
        live.participant_token = give_consent(live.http, token)
        yield live


@pytest.fixture(scope="module")
def socket(server):
    with connect(f"{server.ws}?token={server.participant_token}") as ws:
        assert json.loads(ws.recv(timeout=10))["phase"] == "ready"
        yield ws


def answers_until_pong(ws) -> list[dict]:
    """Everything the server says until the first pong (the session is idle: only pings get one)."""
    replies = []
    while not replies or replies[-1]["type"] != "pong":
        replies.append(json.loads(ws.recv(timeout=10)))
    return replies


@settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(text=messages)
@example(text=json.dumps({**OK_INPUT, "seq": 3.0}))  # a float is no sequence number
@example(text=json.dumps({**OK_INPUT, "steering": True}))  # nor is a boolean an axis
@example(text=json.dumps({**OK_INPUT, "throttle": "1"}))
@example(text=json.dumps(OK_INPUT))
def test_each_fuzzed_message_gets_the_answer_the_protocol_says(socket, text):
    valid = expected_valid(text)
    is_start = valid and json.loads(text)["type"] == "start"
    if is_start:
        return  # a valid start would begin a race; the live-race tests cover it
    socket.send(text)
    socket.send(json.dumps({"type": "ping"}))  # its pong marks the end of the answers
    replies = answers_until_pong(socket)
    if valid and json.loads(text)["type"] == "ping":  # the fuzzed ping got the first pong
        assert replies == [{"type": "pong"}]
        replies = answers_until_pong(socket)
    time.sleep(0.02)  # stay under the participant's message budget (120 messages/s)
    errors = [r for r in replies if r["type"] == "error"]
    assert len(errors) == (0 if valid else 1), (text, errors)
    assert replies[-1] == {"type": "pong"} and len(replies) == len(errors) + 1, replies


def test_the_socket_still_serves_a_race_after_the_fuzzing_and_nothing_was_stored(server, socket):
    db = sqlite3.connect(server.config.db)
    assert db.execute("SELECT COUNT(*) FROM trials").fetchone()[0] == 0
    assert db.execute("SELECT COUNT(*) FROM ticks").fetchone()[0] == 0
    socket.send(json.dumps({"type": "start"}))
    phases = set()
    while "running" not in phases:
        reply = json.loads(socket.recv(timeout=10))
        phases.add(reply.get("phase"))
    assert {"countdown", "running"} <= phases


def test_the_oracle_agrees_with_hand_made_cases():
    ok = OK_INPUT
    assert expected_valid(json.dumps(ok))
    assert expected_valid('{"type": "ping"}')
    assert not expected_valid(json.dumps({**ok, "steering": 1.01}))
    assert not expected_valid(json.dumps({**ok, "seq": True}))
    assert not expected_valid(json.dumps({**ok, "x": 1}))
    assert not expected_valid(json.dumps({**ok, "brake": float("nan")}))
    assert not expected_valid('{"type": "ping", "n": 1}')
    assert not expected_valid("[1]")
    assert expected_valid(json.dumps({**ok, "raw": {"axes": [0.5, -1], "buttons": [1], "keys": ["left"]}}))
    assert expected_valid(json.dumps({**ok, "raw": {}}))
    assert not expected_valid(json.dumps({**ok, "raw": {"axes": [1.5]}}))
    assert not expected_valid(json.dumps({**ok, "raw": {"keys": ["up"]}}))
    assert not expected_valid(json.dumps({**ok, "raw": {"buttons": [0.5] * 33}}))

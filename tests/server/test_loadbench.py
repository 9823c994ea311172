"""The load benchmark runs end to end (a smoke test of its plumbing; its figures are in
app/bench/README.md)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


def test_bench_server_races_paired_sessions_and_reads_lateness_back():
    done = subprocess.run(
        [
            *(sys.executable, "-m", "app.cli", "bench-server"),
            *("--sessions", "2", "--seconds", "10", "--client-nice", "3", "--json"),
        ],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=180,
    )
    assert done.returncode == 0, done.stderr
    report = json.loads(done.stdout)
    assert report["sessions"] == 2 and report["viser"] is True and report["client_nice"] == 3
    assert report["sessions_raced"] == 2
    # input due: the first client sends for all 10 s, the second from 2 s before its start at 5 s
    assert report["inputs_due"] == 60 * (10 + (10 - 3))
    # the first starts at once (7 s of racing after its 3 s countdown at 5 Hz: about 35 ticks),
    # the second 5 s later (about 10), read from SQLite
    assert 20 <= report["ticks"] <= 2 * 50
    burst = report["simultaneous_start"]
    assert burst["sessions"] == 1 and burst["racing_lateness_ms"]["n"] > 0
    assert report["lateness_ms"]["n"] == report["ticks"]
    assert 0 <= report["lateness_ms"]["p50"] <= report["lateness_ms"]["p99"] <= report["lateness_ms"]["max"]
    age = report["input_age_ms"]  # of the fresh inputs the ticks used: at most the stale limit
    assert 0 < age["n"] <= report["ticks"] and 0 <= age["p50"] <= age["max"] <= 500
    assert report["viser_messages"] >= report["ticks"] // 2  # the paired viewers got the scene
    assert report["errors"] == 0 and report["inputs_sent"] > report["inputs_due"] * 0.7


@pytest.mark.parametrize(
    "option",
    [("--sessions", "0"), ("--client-nice", "20"), ("--shared", "1"), ("--shared", "3", "--sessions", "4")],
)
def test_bench_server_rejects_a_bad_option_in_one_line(option):
    done = subprocess.run(
        [sys.executable, "-m", "app.cli", "bench-server", *option],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert done.returncode == 2
    assert done.stderr.strip().count("\n") == 0 and option[0] in done.stderr

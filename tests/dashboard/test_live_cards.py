"""The Live card's tick lateness summary, against percentiles worked out by hand."""

from __future__ import annotations

import pytest

from app.server.dashboard_live import lateness_summary


def test_a_single_late_tick_breaks_the_max_target_only():
    # 99 ticks 1 ms late and one 60 ms late: p99 (linear) at rank 98.01 = 1 + 0.01 * 59 = 1.59 ms
    summary = lateness_summary([0.001] * 99 + [0.060], current=True)
    assert summary["p99_ms"] == pytest.approx(1.59)
    assert summary["max_ms"] == pytest.approx(60.0)
    assert summary["over"] == ["max"] and summary["of"] == "current" and summary["ticks"] == 100


def test_steadily_late_ticks_break_the_p99_target():
    summary = lateness_summary([0.030] * 50, current=False)
    assert summary["over"] == ["p99"] and summary["of"] == "last"


def test_no_ticks_yet_is_no_verdict():
    assert lateness_summary([], current=True) == {
        "ticks": 0,
        "p99_ms": None,
        "max_ms": None,
        "over": [],
        "of": None,
    }

"""Whether a trial's input reached the server well enough for the trial to count."""

from __future__ import annotations

from typing import Any

MAX_STALE_SHARE = 0.05
"""Default share of a trial's ticks that may find the input stale before the trial is invalid [-]."""


def input_health(stale_ticks: int, ticks: int, max_stale_share: float) -> dict[str, Any]:
    """A trial's input health: stale ticks of all [-], their share [-], the limit it was judged by
    [-], and whether the trial counts (its share is at most the limit)."""
    share = stale_ticks / ticks if ticks else 1.0
    return {
        "stale_ticks": int(stale_ticks),
        "ticks": int(ticks),
        "stale_share": share,
        "max_stale_share": float(max_stale_share),
        "valid": share <= max_stale_share,
    }


def invalid_reason(health: dict[str, Any]) -> str:
    """Why a trial with this ``input_health`` does not count, in the participant's words."""
    return (
        f"your input did not reach the server for {health['stale_share']:.0%} of the race "
        f"({health['stale_ticks']} of {health['ticks']} steps; more than {health['max_stale_share']:.0%})"
    )

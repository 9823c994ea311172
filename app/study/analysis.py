"""The protocol's primary outcome, judged by its pre-registered test: what the report holds to."""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from typing import Any

from app.study.protocol import Protocol


def primary_result(
    protocol: Protocol, version: Mapping[str, Any] | None, comparisons: Iterable[Mapping[str, Any]]
) -> dict[str, Any]:
    """The protocol version and its primary test, found among the participant-level comparisons
    (``app.race.human_analysis.participant_analysis``): the comparison of the primary outcome
    between the two controllers in either order, and its test named by ``analysis``.

    Returns {version, sha256, name, primary_outcome, comparison, analysis, alpha, test (or None
    when the data has no such comparison yet), significant (p < alpha; None if not estimable)}.
    """
    first, second = protocol.comparison
    found = None
    for comparison in comparisons:
        if comparison["metric"] == protocol.primary_outcome and {
            comparison["first"],
            comparison["second"],
        } == {
            first,
            second,
        }:
            found = next((t for t in comparison["tests"] if t["method"] == protocol.analysis), None)
            break
    p = found.get("p_value") if found else None
    return {
        "version": version["version"] if version else None,
        "sha256": version["sha256"] if version else None,
        "name": version["name"] if version else protocol.name,
        "frozen_at": version.get("frozen_at") if version else None,
        "primary_outcome": protocol.primary_outcome,
        "comparison": [first, second],
        "analysis": protocol.analysis,
        "alpha": protocol.alpha,
        "test": found,
        "significant": None if p is None else p < protocol.alpha,
    }

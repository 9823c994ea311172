"""The one rule by which a human trial does not count for its data quality.

``ExclusionRules`` holds the limits (a setting: ``ServerSettings`` has the same fields, a study
protocol freezes them); ``judge`` applies them to a trial's stored quality (its ``input_health``
JSON: counts of the trial's ticks that found the input stale, came late, found the page hidden,
without focus or without a recent health report, and the page connections it used). The live
session calls ``judge`` at a trial's end and stores the trial 'invalid' (repeated in the plan)
when a rule fails; the results, the export and ``racelab report`` call it on every stored trial
(``trial_failures``) to say which trials are out and by which rule. Every rule but the stale one
is off (None) unless set.
"""

from __future__ import annotations

from collections.abc import Collection, Mapping
from dataclasses import dataclass
from typing import Any

from pydantic import BaseModel, ConfigDict, Field, ValidationError

MAX_STALE_SHARE = 0.05
"""Default share of a trial's ticks that may find the input stale before the trial is invalid [-]."""

LATE_TICK_MS = 50.0
"""Default lateness beyond which a tick counts as late [ms] (the lateness target's worst tick)."""

SHARE_RULES: dict[str, tuple[str, str]] = {
    "max_stale_share": ("stale", "your input did not reach the server"),
    "max_late_share": ("late", "the server's clock ran late"),
    "max_hidden_share": ("hidden", "the race page was hidden"),
    "max_unfocused_share": ("unfocused", "the race page did not have the keyboard (focus)"),
    "max_unreported_share": ("unreported", "the race page sent no health report"),
}
"""Each share rule: the counted ticks' name in the trial's quality record, and what it means to
the participant."""


class RuleError(ValueError):
    """A malformed set of exclusion rules (unknown name, value out of bounds, wrong type)."""


class ExclusionRules(BaseModel):
    """When a human trial does not count: the largest share of its ticks [-] that may find the
    input stale, come late, find the page hidden, without focus or without a recent health report,
    and the most page connections whose input it may use. None: that rule is not applied."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    max_stale_share: float = Field(MAX_STALE_SHARE, ge=0, le=1)
    """Share of a trial's ticks that may find the input stale (none for 0.5 s) [-]."""
    late_tick_ms: float = Field(LATE_TICK_MS, ge=0, le=10000)
    """A tick that began more than this after its deadline counts as late [ms]."""
    max_late_share: float | None = Field(None, ge=0, le=1)
    """Share of a trial's ticks that may come late (``late_tick_ms``) [-]; None: not judged."""
    max_hidden_share: float | None = Field(None, ge=0, le=1)
    """Share of a trial's ticks during which the race page may be hidden [-]; None: not judged."""
    max_unfocused_share: float | None = Field(None, ge=0, le=1)
    """Share of a trial's ticks during which the page may lack focus [-]; None: not judged."""
    max_unreported_share: float | None = Field(None, ge=0, le=1)
    """Share of a trial's ticks with no page health report of the last 3 s [-]; None: not judged."""
    max_connections: int | None = Field(None, ge=1, le=1000)
    """Most page connections (a reload or another tab is a new one) whose input a trial may use
    [-]; None: not judged."""

    @classmethod
    def from_mapping(cls, values: Mapping[str, Any]) -> ExclusionRules:
        """Rules from a mapping (a settings file, a protocol, a stored trial's record): missing
        names take their default; RuleError naming every unknown name or bad value."""
        if not isinstance(values, Mapping):
            raise RuleError(
                f"exclusion rules must be a mapping of name to value, got {type(values).__name__}"
            )
        try:
            return cls.model_validate(dict(values))
        except ValidationError as error:
            problems = []
            for item in error.errors():
                name = ".".join(str(p) for p in item["loc"]) or "rules"
                if item["type"] == "extra_forbidden":
                    problems.append(f"unknown rule {name!r} (known: {', '.join(cls.model_fields)})")
                else:
                    problems.append(f"{name}: {item['msg']} (got {item.get('input')!r})")
            raise RuleError("bad exclusion rules: " + "; ".join(problems)) from None

    @classmethod
    def of_settings(cls, settings: Any) -> ExclusionRules:
        """The rules named by an object's attributes of the same names (``ServerSettings``)."""
        return cls.from_mapping({name: getattr(settings, name) for name in cls.model_fields})

    @classmethod
    def recorded(cls, quality: Mapping[str, Any]) -> ExclusionRules:
        """The rules a stored trial was judged by: its record's ``rules``, or (stored before other
        rules existed) its ``max_stale_share`` alone."""
        rules = quality.get("rules")
        if isinstance(rules, Mapping):
            return cls.from_mapping(rules)
        return cls(max_stale_share=float(quality.get("max_stale_share", MAX_STALE_SHARE)))


@dataclass(frozen=True)
class Failure:
    """A rule a trial failed: its name, and why, in the participant's words."""

    rule: str
    reason: str


def _share(quality: Mapping[str, Any], name: str) -> float | None:
    """The share of ticks counted under ``name`` [-]: as recorded, else from the counts (no ticks:
    1.0), None when the record does not count them."""
    share = quality.get(f"{name}_share")
    if share is not None:
        return float(share)
    count, ticks = quality.get(f"{name}_ticks"), quality.get("ticks")
    if count is None or ticks is None:
        return None
    return count / ticks if ticks else 1.0


def judge(quality: Mapping[str, Any], rules: ExclusionRules) -> list[Failure]:
    """Every rule of ``rules`` the trial's quality record fails, in ``SHARE_RULES`` order, then the
    connections rule. A rule whose count the record lacks (stored before it existed) is not judged."""
    failures = []
    for rule, (name, what) in SHARE_RULES.items():
        limit = getattr(rules, rule)
        share = _share(quality, name)
        if limit is None or share is None or share <= limit:
            continue
        count, ticks = quality.get(f"{name}_ticks"), quality.get("ticks")
        steps = f" ({count} of {ticks} steps; more than {limit:.0%})" if count is not None else ""
        failures.append(Failure(rule, f"{what} for {share:.0%} of the race{steps}"))
    connections = quality.get("connections")
    limit = rules.max_connections
    if limit is not None and isinstance(connections, list) and len(connections) > limit:
        failures.append(
            Failure(
                "max_connections",
                f"your input came over {len(connections)} page connections (reloads or tabs; at most {limit})",
            )
        )
    return failures


def invalid_reason(failures: list[Failure]) -> str:
    """Why a trial with these failures does not count, in the participant's words (one sentence)."""
    return "; ".join(f.reason for f in failures)


def trial_failures(trial: Mapping[str, Any], rules: ExclusionRules | None = None) -> list[Failure]:
    """The rules a stored trial fails: ``rules`` if given, else those recorded with it. A trial
    without a quality record (simulated) fails none."""
    quality = trial.get("input_health")
    if not isinstance(quality, Mapping):
        return []
    return judge(quality, rules if rules is not None else ExclusionRules.recorded(quality))


def exclusion_reason(
    trial: Mapping[str, Any],
    withdrawn: Collection[str],
    failures: list[Failure],
    outcomes: Collection[str],
    pilots: Collection[str] = (),
) -> str | None:
    """Why a stored trial does not count, the first that applies: 'withdrawn' (its participant's
    id is in ``withdrawn``), 'pilot' (in ``pilots``: pilots left out), its status when not
    'finished' (aborted, invalid, running), 'practice', 'data_quality' (``failures``: the rules it
    fails), 'no_outcome' (not one of ``outcomes``); None when it counts."""
    if trial["participant_id"] in withdrawn:
        return "withdrawn"
    if trial["participant_id"] in pilots:
        return "pilot"
    if trial.get("status") != "finished":
        return str(trial.get("status"))
    if trial.get("practice"):
        return "practice"
    if failures:
        return "data_quality"
    if trial.get("outcome") not in outcomes:
        return "no_outcome"
    return None

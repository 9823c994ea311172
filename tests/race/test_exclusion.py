"""The exclusion rules: one clear error for a bad rule set, every rule judged against hand-made
quality records, the tick counts behind a record, and ServerSettings offering the same rules."""

from __future__ import annotations

import pytest

from app.live.input_health import TrialQuality
from app.race.exclusion import ExclusionRules, RuleError, exclusion_reason, judge, trial_failures
from app.race.trial import OUTCOMES
from app.server.config import ServerSettings


def test_rules_from_a_mapping_take_defaults_and_name_every_problem():
    rules = ExclusionRules.from_mapping({"max_hidden_share": 0.1})
    assert rules.max_stale_share == 0.05 and rules.max_hidden_share == 0.1 and rules.max_late_share is None
    with pytest.raises(RuleError) as caught:
        ExclusionRules.from_mapping({"max_stale_share": 1.5, "max_hiden_share": 0.1, "max_connections": 0})
    message = str(caught.value)
    assert "unknown rule 'max_hiden_share'" in message and "max_hidden_share" in message  # the known ones
    assert "max_stale_share: Input should be less than or equal to 1 (got 1.5)" in message
    assert "max_connections: Input should be greater than or equal to 1 (got 0)" in message
    with pytest.raises(RuleError, match="must be a mapping"):
        ExclusionRules.from_mapping([("max_stale_share", 0.1)])  # type: ignore[arg-type]
    with pytest.raises(RuleError, match="max_late_share"):
        ExclusionRules.from_mapping({"max_late_share": float("nan")})


def record(**counts: int) -> dict:
    ticks = counts.pop("ticks", 100)
    out: dict = {"ticks": ticks, "connections": [1]}
    for name, count in counts.items():
        out[f"{name}_ticks"] = count
        out[f"{name}_share"] = count / ticks if ticks else 1.0
    return out


def test_the_stale_rule_keeps_its_limit_inclusive_and_its_words():
    rules = ExclusionRules.from_mapping({})
    assert judge(record(stale=5), rules) == []  # 5 % is allowed
    (failure,) = judge(record(stale=6), rules)
    assert failure.rule == "max_stale_share"
    assert (
        failure.reason
        == "your input did not reach the server for 6% of the race (6 of 100 steps; more than 5%)"
    )
    assert [f.rule for f in judge(record(stale=0, ticks=0), rules)] == ["max_stale_share"]  # no ticks: 100 %


def test_every_rule_fails_only_when_set_and_exceeded():
    quality = record(stale=0, late=20, hidden=15, unfocused=30, unreported=2)
    quality["connections"] = [1, 2, 3]
    assert judge(quality, ExclusionRules.from_mapping({})) == []  # the others are off by default
    strict = ExclusionRules.from_mapping(
        {
            "max_late_share": 0.2,  # 20 % late: at the limit, passes
            "max_hidden_share": 0.1,
            "max_unfocused_share": 0.25,
            "max_unreported_share": 0.01,
            "max_connections": 2,
        }
    )
    failures = judge(quality, strict)
    assert [f.rule for f in failures] == [
        "max_hidden_share",
        "max_unfocused_share",
        "max_unreported_share",
        "max_connections",
    ]
    assert (
        failures[0].reason == "the race page was hidden for 15% of the race (15 of 100 steps; more than 10%)"
    )
    assert failures[3].reason.startswith("your input came over 3 page connections")


def test_a_trial_is_judged_by_the_rules_recorded_with_it_unless_others_are_given():
    old = {"input_health": {"stale_ticks": 8, "ticks": 100, "stale_share": 0.08, "max_stale_share": 0.1}}
    assert trial_failures(old) == []  # judged by its own 10 % limit
    assert [f.rule for f in trial_failures(old, ExclusionRules.from_mapping({}))] == ["max_stale_share"]
    hidden = {"input_health": {**record(hidden=40), "rules": {"max_hidden_share": 0.5}}}
    assert trial_failures(hidden) == []
    assert trial_failures({"input_health": None}) == []  # simulated: no record, no rule
    assert trial_failures({"input_health": record(hidden=40)}) == []  # no count is judged by an unset rule


def test_the_first_reason_a_trial_is_left_out():
    failed = trial_failures({"input_health": record(stale=50)})
    finished = {"participant_id": "p1", "status": "finished", "practice": 0, "outcome": "blocked"}
    assert exclusion_reason(finished, {"p1"}, failed, OUTCOMES) == "withdrawn"
    assert exclusion_reason({**finished, "status": "invalid"}, set(), failed, OUTCOMES) == "invalid"
    assert exclusion_reason({**finished, "practice": 1}, set(), failed, OUTCOMES) == "practice"
    assert exclusion_reason(finished, set(), failed, OUTCOMES) == "data_quality"
    assert exclusion_reason(finished, set(), [], OUTCOMES) is None


def test_a_trials_tick_counts_and_record():
    quality = TrialQuality(late_tick_s=0.05)
    visible = {"received_s": 100.0, "visible": True, "focused": True}
    hidden = {"received_s": 100.0, "visible": False, "focused": False}
    ticks = [  # (stale, late [s], connection, page, now [s])
        (False, 0.01, 1, visible, 100.5),
        (True, 0.06, 1, visible, 101.0),
        (False, 0.05, 1, hidden, 102.0),  # 0.05 s is not late: more than late_tick_s is
        (False, 0.2, 2, hidden, 103.0),  # the report is 3.0 s old: still fresh
        (True, 0.0, 2, hidden, 103.5),  # 3.5 s old: lost
        (False, 0.0, None, None, 104.0),  # no report at all
    ]
    for stale, late, connection, page, now in ticks:
        quality.count(stale=stale, late_s=late, connection=connection, page=page, now_s=now)
    made = quality.record(6, ExclusionRules.from_mapping({"max_unreported_share": 0.5}))
    assert (made["stale_ticks"], made["late_ticks"], made["hidden_ticks"], made["unfocused_ticks"]) == (
        2,
        2,
        2,
        2,
    )
    assert made["unreported_ticks"] == 2 and made["connections"] == [1, 2] and made["ticks"] == 6
    assert made["stale_share"] == pytest.approx(1 / 3) and made["unreported_share"] == pytest.approx(1 / 3)
    assert made["failed"] == ["max_stale_share"] and made["valid"] is False
    assert made["max_stale_share"] == 0.05 and made["rules"]["max_unreported_share"] == 0.5


def test_server_settings_offer_every_rule_with_its_default_and_bounds():
    settings = ServerSettings()
    assert ExclusionRules.of_settings(settings) == ExclusionRules.from_mapping({})
    for name, rule in ExclusionRules.model_fields.items():
        setting = ServerSettings.model_fields[name]
        assert setting.default == rule.default and setting.annotation == rule.annotation, name
        assert [str(m) for m in setting.metadata] == [str(m) for m in rule.metadata], name
    with pytest.raises(ValueError, match="max_hidden_share"):
        ServerSettings(max_hidden_share=2.0)

"""Closest approach, passing attempts and time alongside, against ticks worked out by hand."""

from __future__ import annotations

import math

import pytest

from app.race.human_measures import measures_by_controller, trial_measures

# ego at x = 10, the opponent 0.3 m to its side; gaps 1.0 0.5 | 0.2 0.1 | 0.4 | 0.25 -0.2 | -0.5
# (| = alongside begins or ends; one robot length 0.3 m): alongside 4 ticks = 0.8 s at dt 0.2;
# two attempts (0.5 -> 0.2 and 0.4 -> 0.25: each from a gap >= 0.3); closest gap -0.5; closest
# centres at gap 0.1: sqrt(0.1^2 + 0.3^2)
OPPONENT_X = [9.0, 9.5, 9.8, 9.9, 9.6, 9.75, 10.2, 10.5]
TICKS = [{"ego_x": 10.0, "ego_y": 0.0, "opponent_x": x, "opponent_y": 0.3} for x in OPPONENT_X]


def test_one_trials_measures_by_hand():
    got = trial_measures(TICKS, dt=0.2, robot_size=0.3)
    assert got["alongside_s"] == pytest.approx(0.8)
    assert got["passing_attempts"] == 2
    assert got["closest_gap_m"] == pytest.approx(-0.5)
    assert got["closest_distance_m"] == pytest.approx(math.sqrt(0.1**2 + 0.3**2))


def test_a_trial_without_ticks_has_no_measures():
    assert set(trial_measures([], dt=0.2, robot_size=0.3).values()) == {None}


def test_by_controller_the_participant_is_the_unit():
    # p1: conventional trials alongside 1.0 and 0.6 s (mean 0.8), mixed 0.2; p2: 0.4 and 0.0
    trials = [
        {"id": 1, "participant_id": "p1", "controller": "conventional"},
        {"id": 2, "participant_id": "p1", "controller": "conventional"},
        {"id": 3, "participant_id": "p1", "controller": "mixed"},
        {"id": 4, "participant_id": "p2", "controller": "conventional"},
        {"id": 5, "participant_id": "p2", "controller": "mixed"},
    ]
    alongside = {1: 1.0, 2: 0.6, 3: 0.2, 4: 0.4, 5: 0.0}
    measures = {
        i: {"alongside_s": a, "closest_gap_m": 0.0, "closest_distance_m": 0.0, "passing_attempts": 0}
        for i, a in alongside.items()
    }
    result = measures_by_controller(trials, measures)["measures"]["alongside_s"]
    conventional, mixed = result["per_controller"][:2]
    assert conventional["mean"] == pytest.approx((0.8 + 0.4) / 2) and conventional["n"] == 2
    assert mixed["mean"] == pytest.approx((0.2 + 0.0) / 2)
    (test,) = [t for t in result["tests"] if {t["first"], t["second"]} == {"conventional", "mixed"}]
    assert test["p_value"] == pytest.approx(0.5)  # both differences negative: 2 * (1/2)^2

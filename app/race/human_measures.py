"""How a person raced, per trial: closest approach, passing attempts and time alongside.

From a trial's ticks (the robots' positions at each 5 Hz step), with the gap as everywhere in
RaceLab: ego x minus opponent x [m], positive while the ego leads.

- ``closest_gap_m``: the smallest gap of the trial [m] (negative once the opponent got ahead);
- ``closest_distance_m``: the smallest distance between the robots' centres [m];
- ``alongside_s``: time with the robots side by side, |gap| < one robot length (their footprints'
  extents along the track overlap) [s];
- ``passing_attempts``: how often the opponent came alongside from behind (a tick alongside
  after one with gap >= one robot length) [-].

By controller (``measures_by_controller``), as the rates: each participant's mean over their
counted trials first, then the mean of those with its 95 % t interval, and the exact Wilcoxon
test on the participants' differences for each pair of controllers.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from typing import Any

from app.race.human_analysis import summarise

MEASURES = ("closest_gap_m", "closest_distance_m", "alongside_s", "passing_attempts")
"""The per-trial measures, in the order the views list them."""


def trial_measures(ticks: Sequence[Mapping[str, Any]], dt: float, robot_size: float) -> dict[str, Any]:
    """The measures of one trial's ticks (each with ego_x, ego_y, opponent_x, opponent_y [m]),
    dt: the step [s], robot_size: a robot's length [m]. None for each measure of a trial without ticks."""
    if not ticks:
        return dict.fromkeys(MEASURES)
    gaps = [t["ego_x"] - t["opponent_x"] for t in ticks]
    distances = [math.hypot(t["ego_x"] - t["opponent_x"], t["ego_y"] - t["opponent_y"]) for t in ticks]
    alongside = [abs(g) < robot_size for g in gaps]
    attempts = sum(
        1
        for before, now, side in zip(gaps, gaps[1:], alongside[1:], strict=False)
        if side and before >= robot_size
    )
    return {
        "closest_gap_m": min(gaps),
        "closest_distance_m": min(distances),
        "alongside_s": sum(alongside) * dt,
        "passing_attempts": attempts,
    }


def measures_by_controller(
    trials: Iterable[Mapping[str, Any]], measures: Mapping[int, Mapping[str, Any]]
) -> dict[str, Any]:
    """Each measure by controller over the counted ``trials`` (participant_id, controller, id),
    their ``measures`` by trial id: per controller the participants' means' mean with its interval,
    and the paired Wilcoxon tests (``app.race.human_analysis.summarise``)."""
    from app.race.results import controllers_of

    rows = [t for t in trials if t["id"] in measures]
    controllers: list[str | None] = list(controllers_of(rows))
    out = {}
    for name in MEASURES:
        values = [
            (t["participant_id"], t["controller"], float(measures[t["id"]][name]))
            for t in rows
            if measures[t["id"]][name] is not None
        ]
        out[name] = summarise(values, controllers, name)
    return {"controllers": [c for c in controllers if c is not None], "trials": len(rows), "measures": out}


def step_and_size(settings: Mapping[str, Any] | None) -> tuple[float, float]:
    """(dt [s], robot size [m]) from a trial's stored settings; the defaults where it has none."""
    from controllers.config import Settings

    default = Settings()
    settings = settings or {}
    dt = (settings.get("trial") or {}).get("dt", default.trial.dt)
    size = (settings.get("track") or {}).get("robot_size", default.track.robot_size)
    return float(dt), float(size)


def study_measures(
    trials: Iterable[Mapping[str, Any]], excluded_ids: Iterable[int], positions: Any
) -> dict[str, Any]:
    """``measures_by_controller`` of the human trials the results count: finished, measured, not
    in ``excluded_ids``. positions: ``Store.tick_positions`` (trial ids -> their ticks)."""
    out = set(excluded_ids)
    counted = [
        t
        for t in trials
        if t["participant_id"] != "sim"
        and t["status"] == "finished"
        and not t["practice"]
        and t["id"] not in out
    ]
    ticks = positions([t["id"] for t in counted])
    measures = {
        t["id"]: trial_measures(ticks[t["id"]], *step_and_size(t.get("settings")))
        for t in counted
        if t["id"] in ticks
    }
    return measures_by_controller(counted, measures)

"""Rates of races against several chasers: for the race ("blocked all") and per chaser.

A race's summary (``app.race.multi.RaceResult.to_dict``) has the ego's ``outcome``,
``overtaken_by`` and a ``chasers`` list. The race's rates (``METRICS``):

- blocking: no chaser got past before the race ended, collisions counted as blocks (the paper's
  count, "blocked all");
- clean: ``blocked``: no chaser got past and no collision of any kind;
- collision: the ego collided with a chaser; chaser_collision: two chasers collided;
- overtake: at least one chaser got past (``overtaken_by`` >= 1, whatever ended the race).

Per chaser: blocking (it did not get past), clean (it did not get past and was in no collision:
a race ended early by the collision of two others counts as clean for it, and the race's
collisions stand beside it), passed, and collided (it was one of the two robots of the race's
collision).
A two-robot trial's summary has no ``overtaken_by``; for it every rate is its outcome's, as before.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from app.race.stats import wilson_interval

METRICS = ("blocking", "clean", "collision", "chaser_collision", "overtake")
"""The race's rates, in table order."""

TWO_ROBOT_OUTCOMES = {
    "blocking": ("blocked", "collision"),
    "clean": ("blocked",),
    "collision": ("collision",),
    "chaser_collision": (),
    "overtake": ("overtaken",),
}
"""The outcomes each rate counts in a two-robot trial."""


def is_race(summary: Mapping[str, Any]) -> bool:
    """Whether a trial summary is of a race against several chasers."""
    return "overtaken_by" in summary


def succeeded(summary: Mapping[str, Any], metric: str) -> bool:
    """Whether one trial counts for ``metric`` (module docstring)."""
    if not is_race(summary):
        return summary["outcome"] in TWO_ROBOT_OUTCOMES[metric]
    outcome, passed = summary["outcome"], summary["overtaken_by"]
    if metric == "blocking":
        return passed == 0
    if metric == "overtake":
        return passed > 0
    if metric == "clean":
        return outcome == "blocked"
    if metric in ("collision", "chaser_collision"):
        return outcome == metric
    raise ValueError(f"unknown metric {metric!r}")


def _rate(hits: int, n: int) -> dict[str, float]:
    low, high = wilson_interval(hits, n)
    return {"count": hits, "rate": hits / n if n else 0.0, "ci_low": low, "ci_high": high}


def race_rates(summaries: list[Mapping[str, Any]]) -> dict[str, Any]:
    """The race's rates (``METRICS``, each count, rate and 95 % Wilson interval), the distribution of
    ``overtaken_by`` (``overtaken_by_counts[k]``: races in which k chasers got past) and per chaser
    (in race order) its kind, blocking, clean, passed and collided rates and its median pass time."""
    n = len(summaries)
    out: dict[str, Any] = {"trials": n}
    for metric in METRICS:
        out[metric] = _rate(sum(succeeded(s, metric) for s in summaries), n)
    size = max((len(s["chasers"]) for s in summaries), default=0)
    out["overtaken_by_counts"] = [sum(s["overtaken_by"] == k for s in summaries) for k in range(size + 1)]
    chasers = []
    for i in range(size):
        own = [s["chasers"][i] for s in summaries]
        clean = sum(c["outcome"] == "blocked" for c in own)
        times = sorted(c["passed_s"] for c in own if c["passed_s"] is not None)
        chasers.append(
            {
                "kind": own[0]["kind"] if own else "",
                "blocking": _rate(sum(c["passed_s"] is None for c in own), n),
                "clean": _rate(clean, n),
                "passed": _rate(sum(c["passed_s"] is not None for c in own), n),
                "collided": _rate(sum(c["outcome"] in ("collision", "chaser_collision") for c in own), n),
                "median_pass_s": times[len(times) // 2] if times else None,
                "braked_steps": sum(c.get("braked", 0) for c in own),
            }
        )
    out["chasers"] = chasers
    return out


def format_race_table(rows: list[dict[str, Any]]) -> str:
    """Races against several chasers as text: a line per (race, controller) with the race's rates,
    then a line per chaser. Each row: ``race``, ``controller``, ``race_rates`` (``race_rates``) and
    ``decision_mean_ms``, the mean wall time of the ego's decision [ms]."""
    header = (
        f"{'race':<22} {'controller':<12} {'n':>4} {'blocked all':>11} {'clean':>7} {'coll.':>5} "
        f"{'ch-coll.':>8} {'overtaken by 0/1/..':>19} {'decision':>9}"
    )
    lines = [header, "-" * len(header)]
    for row in rows:
        r = row["race_rates"]
        by = "/".join(str(c) for c in r["overtaken_by_counts"])
        lines.append(
            f"{row['race']:<22} {row['controller']:<12} {r['trials']:>4} {r['blocking']['rate']:>11.1%} "
            f"{r['clean']['rate']:>7.1%} {r['collision']['count']:>5} {r['chaser_collision']['count']:>8} "
            f"{by:>19} {row.get('decision_mean_ms', 0.0) * 1000:>6.0f} us"
        )
        for i, c in enumerate(r["chasers"], start=1):
            when = "" if c["median_pass_s"] is None else f", median pass at {c['median_pass_s']:.1f} s"
            lines.append(
                f"  chaser {i} {c['kind']:<8} blocking {c['blocking']['rate']:6.1%}  clean {c['clean']['rate']:6.1%}"
                f"  passed {c['passed']['count']:>3}  collided {c['collided']['count']:>3}{when}"
            )
    return "\n".join(lines)

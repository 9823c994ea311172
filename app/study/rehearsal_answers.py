"""How a scripted rehearsal participant remembers a race and answers the questionnaires about it.

The participant never learns which controller drove the blue robot (the page does not say); they
answer from what they lived through in the trials asked about (``RaceMemory``: the outcome, how
close they came, the walls they touched, how often the robot moved across their path) and from
their own skill: a worse driver reports more workload, a race ending in a collision more
frustration and a more aggressive, less fair robot. So the answers differ by controller only as
much as the races did. Each answer is drawn from the participant's seed and the questionnaire
occasion, so a rehearsal repeats its answers.

The shipped templates' items (``nasa_tlx``, ``robot_behaviour``) have their own rule
(``TLX_RULES``, ``ROBOT_RULES``); any other item gets a plain answer of its kind: the middle of a
scale with noise, a seeded option, a short text, or a skip when it is optional.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

CLOSE_M = 0.6
"""A step counts as close when the participant is less than this behind the ego [m]."""
CROSSING_SPEED = 0.1
"""Lateral speed of the ego towards the participant above which, while close, it counts as
crossing their path [m/s]."""


@dataclass
class RaceMemory:
    """What the participant remembers of one race: its outcome, the steps it had, the closest
    distance behind the ego (ego x - own x) [m], and the steps they were close, touched a wall or
    saw the ego cross towards them."""

    outcome: str | None = None
    steps: int = 0
    closest_m: float = math.inf
    close_steps: int = 0
    wall_steps: int = 0
    crossing_steps: int = 0
    _last: tuple[float, float] | None = field(default=None, repr=False)

    def see(self, t: float, own_y: float, own_x: float, ego_x: float, ego_y: float, wall: int) -> None:
        """One running state at race time ``t`` [s]: own and ego positions [m], wall contact."""
        if self._last is not None and t <= self._last[0] + 1e-9:
            return
        behind = ego_x - own_x
        self.steps += 1
        self.closest_m = min(self.closest_m, behind)
        close = 0.0 < behind < CLOSE_M
        self.close_steps += close
        self.wall_steps += wall != 0
        if self._last is not None and close:
            towards = (ego_y - self._last[1]) * math.copysign(1.0, own_y - ego_y) / (t - self._last[0])
            self.crossing_steps += towards > CROSSING_SPEED
        self._last = (t, ego_y)


@dataclass(frozen=True)
class Experience:
    """The races a questionnaire asks about, as shares of the races (collision, blocked, overtaken)
    or of their steps (close, wall, crossing) [-], and the participant's skill [-]."""

    skill: float
    collision: float
    blocked: float
    overtaken: float
    close: float
    wall: float
    crossing: float

    @classmethod
    def of(cls, skill: float, races: list[RaceMemory]) -> Experience:
        """From the races remembered (none: an average race, e.g. at the end of the study)."""
        finished = [r for r in races if r.outcome is not None]
        steps = max(1, sum(r.steps for r in finished))

        def share(outcome: str) -> float:
            return sum(r.outcome == outcome for r in finished) / len(finished) if finished else 0.0

        return cls(
            skill=skill,
            collision=share("collision"),
            blocked=share("blocked"),
            overtaken=share("overtaken"),
            close=sum(r.close_steps for r in finished) / steps,
            wall=sum(r.wall_steps for r in finished) / steps,
            crossing=sum(r.crossing_steps for r in finished) / max(1, sum(r.close_steps for r in finished)),
        )


Rule = Callable[[Experience], float]
"""An item's expected answer from the experience, on the item's own scale."""

TLX_RULES: dict[str, Rule] = {
    "mental": lambda e: 70 - 35 * e.skill + 15 * e.collision + 15 * e.close,
    "physical": lambda e: 35 - 15 * e.skill + 60 * e.wall,
    "temporal": lambda e: 45 - 10 * e.skill + 25 * e.close,
    "performance": lambda e: 70 - 30 * e.skill + 20 * e.collision - 40 * e.overtaken - 20 * e.close,
    "effort": lambda e: 75 - 30 * e.skill + 15 * e.close,
    "frustration": lambda e: 25 + 45 * e.collision + 20 * e.blocked * (1 - e.skill) + 40 * e.wall,
}
"""NASA-TLX scales, 0-100 (higher: more load; performance 0 'Perfect' to 100 'Failure')."""

ROBOT_RULES: dict[str, Rule] = {
    "aggressive": lambda e: 2.5 + 5 * e.collision + 3 * e.crossing,
    "predictable": lambda e: 4.5 + 1.0 * e.skill - 3 * e.collision - 2 * e.crossing,
    "fair": lambda e: 5.5 - 4 * e.collision - 1.5 * e.crossing,
    "hard_to_pass": lambda e: 3.0 + 2 * e.blocked + 2 * (1 - e.close) - 3 * e.overtaken,
}
"""The robot-behaviour items, 7-point scales (1 strongly disagree / very easy ... 7)."""

RULES = {"nasa_tlx": TLX_RULES, "robot_behaviour": ROBOT_RULES}
"""Rules by questionnaire id, then item id."""

SLIDER_SD = 8.0
"""Spread of a slider answer around its rule [points of 100]."""
LIKERT_SD = 0.6
"""Spread of a likert answer around its rule [points]."""


def answer(item: dict, questionnaire_id: str, experience: Experience, rng: np.random.Generator):
    """The value for ``item`` (the page's item object: kind, points, step, options, ...): a number
    for likert and slider, the option or a text, or None to skip an optional text."""
    kind = item["kind"]
    rule = RULES.get(questionnaire_id, {}).get(item["id"])
    if kind == "slider":
        step = float(item.get("step") or 1.0)
        expected = rule(experience) if rule else 50.0
        value = min(max(round(float(rng.normal(expected, SLIDER_SD)) / step) * step, 0.0), 100.0)
        return int(value) if value.is_integer() else value
    if kind == "likert":
        points = int(item["points"])
        expected = rule(experience) if rule else (points + 1) / 2
        return int(min(max(round(float(rng.normal(expected, LIKERT_SD))), 1), points))
    if kind == "choice":
        options = item["options"]
        return options[int(rng.integers(len(options)))]
    if not item.get("required", True):
        return None
    return "(a scripted rehearsal participant)"[: int(item.get("max_length") or 500)]

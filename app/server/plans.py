"""A participant's plan: practice trials, then N trials of each controller, counterbalanced."""

from __future__ import annotations

import numpy as np

from app.race.players import CONTROLLERS


def make_plan(number: int, *, practice: int, trials_per_controller: int, seed: int) -> dict:
    """The plan of the ``number``-th participant (0-based, in order of creation).

    Counterbalanced across participants: even numbers start with 'conventional', odd with
    'mixed', and the controllers then alternate trial by trial (ABAB... or BABA...). Both
    controllers meet the same N start seeds, each in its own seeded shuffled order, so the
    comparison is paired. Practice trials come first, alternating controllers, with seeds of
    their own. Returns {"practice_count", "trials_per_controller", "seed", "first", "trials": [...]},
    each trial {"index", "controller", "seed", "practice"}.
    """
    if practice < 0 or trials_per_controller < 1:
        raise ValueError("a plan needs practice >= 0 and trials_per_controller >= 1")
    rng = np.random.default_rng([seed, number])
    first = CONTROLLERS[number % 2]
    second = CONTROLLERS[(number + 1) % 2]
    starts = [int(s) for s in rng.integers(0, 2**31 - 1, size=trials_per_controller)]
    order = {c: [int(s) for s in rng.permutation(starts)] for c in (first, second)}
    items = []
    for i in range(practice):
        items.append(
            {"controller": (first, second)[i % 2], "seed": int(rng.integers(0, 2**31 - 1)), "practice": True}
        )
    for i in range(trials_per_controller):
        for controller in (first, second):
            items.append({"controller": controller, "seed": order[controller][i], "practice": False})
    for index, item in enumerate(items):
        item["index"] = index
    return {
        "practice_count": practice,
        "trials_per_controller": trials_per_controller,
        "seed": seed,
        "first": first,
        "trials": items,
    }

"""A participant's plan: practice trials, then N trials of each controller, counterbalanced."""

from __future__ import annotations

import numpy as np

from app.race.players import CONTROLLERS


def make_plan(
    number: int,
    *,
    practice: int,
    trials_per_controller: int,
    seed: int,
    controllers: tuple[str, ...] = CONTROLLERS,
) -> dict:
    """The plan of the ``number``-th participant (0-based, in order of creation).

    Counterbalanced across participants: even numbers start with 'conventional', odd with
    'mixed', and the controllers then alternate trial by trial (ABAB... or BABA...). Both
    controllers meet the same N start seeds, each in its own seeded shuffled order, so the
    comparison is paired. Practice trials come first, alternating controllers, with seeds of
    their own. Returns {"practice_count", "trials_per_controller", "seed", "first", "trials": [...]},
    each trial {"index", "controller", "seed", "practice"}. ``controllers`` (default the paper's
    two; e.g. with 'safe') rotate alike: participant n starts with the (n mod k)-th.
    """
    if practice < 0 or trials_per_controller < 1:
        raise ValueError("a plan needs practice >= 0 and trials_per_controller >= 1")
    if not controllers or len(set(controllers)) != len(controllers):
        raise ValueError("a plan needs distinct controllers")
    rng = np.random.default_rng([seed, number])
    k = len(controllers)
    rotation = tuple(controllers[(number + i) % k] for i in range(k))
    first = rotation[0]
    starts = [int(s) for s in rng.integers(0, 2**31 - 1, size=trials_per_controller)]
    order = {c: [int(s) for s in rng.permutation(starts)] for c in rotation}
    items = []
    for i in range(practice):
        items.append(
            {"controller": rotation[i % k], "seed": int(rng.integers(0, 2**31 - 1)), "practice": True}
        )
    for i in range(trials_per_controller):
        for controller in rotation:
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


def blocks_of(plan_items: list[dict]) -> list[list[dict]]:
    """The plan's blocks, in order: each a maximal run of consecutive items with the same ``block``
    (0-based block number); for items without ``block`` (plans from before blocks), a maximal run
    of consecutive items with the same controller and practice flag."""
    blocks: list[list[dict]] = []

    def key(item: dict) -> tuple:
        return ("block", item["block"]) if "block" in item else (item["controller"], bool(item["practice"]))

    for item in plan_items:
        if blocks and key(blocks[-1][-1]) == key(item):
            blocks[-1].append(item)
        else:
            blocks.append([item])
    return blocks

"""A participant's plan: practice trials, then N trials of each controller, counterbalanced.

Two orders: ``alternating`` (the controllers take turns trial by trial, practice first: the
plans of a server without a protocol file) and ``blocked`` (all of a controller's trials of a
block in a row, each block opened by its own practice trials). The order of the controllers
comes from a counterbalancing design (``app.study.designs``), by participant number.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from app.race.players import CONTROLLERS
from app.study.designs import order_for

ORDERS = ("alternating", "blocked")
"""How a plan orders its trials."""


def blocks_of(plan_items: Sequence[Mapping[str, Any]]) -> list[list[Mapping[str, Any]]]:
    """The plan's blocks, in order: each a list of its consecutive plan items.

    A block is a maximal run of consecutive plan items with the same ``block``; for plans
    without ``block`` (old databases), a maximal run of consecutive items with the same
    controller and practice flag.
    """
    blocks: list[list[Mapping[str, Any]]] = []
    last: object = None
    for item in plan_items:
        key = (
            ("block", item["block"])
            if "block" in item
            else ("run", item["controller"], bool(item["practice"]))
        )
        if not blocks or key != last:
            blocks.append([])
        blocks[-1].append(item)
        last = key
    return blocks


def make_plan(
    number: int,
    *,
    practice: int,
    trials_per_controller: int,
    seed: int,
    controllers: tuple[str, ...] = CONTROLLERS,
    order: str = "alternating",
    blocks_per_controller: int = 1,
    counterbalancing: str = "rotation",
) -> dict:
    """The plan of the ``number``-th participant (0-based, in order of creation).

    Counterbalanced across participants: participant n meets the controllers in row n of the
    ``counterbalancing`` design (default ``rotation``: even numbers start with 'conventional', odd
    with 'mixed'). ``alternating``: the controllers take turns trial by trial in that order
    (ABAB... or BABA...), after ``practice`` practice trials that take turns too. ``blocked``:
    ``blocks_per_controller`` blocks of each controller (1: AAAA BBBB; 2: AA BB AA BB), each
    block's controllers in the row's order, each block opened by ``practice`` practice trials of
    its controller. Every controller meets the same N start seeds, each in its own seeded
    shuffled order, so the comparison is paired; practice trials have seeds of their own.
    Returns {"practice_count" (all practice trials), "trials_per_controller", "seed", "first"
    (first measured controller), "design", "trials": [...]}, each trial {"index", "controller",
    "seed", "practice", "block"} (``block``: 0-based block number, see ``blocks_of``).
    ``design``: order, counterbalancing, blocks_per_controller, ``row`` (the participant's
    controller order) and ``blocks`` (each block's controller, in order).
    """
    if practice < 0 or trials_per_controller < 1:
        raise ValueError("a plan needs practice >= 0 and trials_per_controller >= 1")
    if not controllers or len(set(controllers)) != len(controllers):
        raise ValueError("a plan needs distinct controllers")
    if order not in ORDERS:
        raise ValueError(f"unknown order {order!r}; use one of {', '.join(ORDERS)}")
    if blocks_per_controller < 1 or trials_per_controller % blocks_per_controller:
        raise ValueError(
            f"{trials_per_controller} trials per controller cannot be split into "
            f"{blocks_per_controller} equal blocks"
        )
    rng = np.random.default_rng([seed, number])
    row = order_for(number, tuple(controllers), counterbalancing)
    starts = [int(s) for s in rng.integers(0, 2**31 - 1, size=trials_per_controller)]
    shuffled = {c: [int(s) for s in rng.permutation(starts)] for c in row}
    if order == "alternating":
        items = _alternating(rng, row, shuffled, practice, trials_per_controller)
    else:
        items = _blocked(rng, row, shuffled, practice, trials_per_controller, blocks_per_controller)
    for index, item in enumerate(items):
        item["index"] = index
    blocks = blocks_of(items)
    return {
        "practice_count": sum(1 for item in items if item["practice"]),
        "trials_per_controller": trials_per_controller,
        "seed": seed,
        "first": next(item["controller"] for item in items if not item["practice"]),
        "design": {
            "order": order,
            "counterbalancing": counterbalancing,
            "blocks_per_controller": blocks_per_controller if order == "blocked" else None,
            "row": list(row),
            "blocks": [block[0]["controller"] for block in blocks],
        },
        "trials": items,
    }


def _alternating(
    rng: np.random.Generator, row: tuple[str, ...], shuffled: dict, practice: int, n: int
) -> list[dict]:
    """Practice first, taking turns in the row's order, then N cycles of the row; a block is a run
    of one controller (here: one trial, unless there is one controller)."""
    k = len(row)
    items: list[dict] = []
    for i in range(practice):
        items.append({"controller": row[i % k], "seed": int(rng.integers(0, 2**31 - 1)), "practice": True})
    for i in range(n):
        for controller in row:
            items.append({"controller": controller, "seed": shuffled[controller][i], "practice": False})
    block = -1
    for previous, item in zip([None, *items], items, strict=False):
        if previous is None or (previous["controller"], previous["practice"]) != (
            item["controller"],
            item["practice"],
        ):
            block += 1
        item["block"] = block
    return items


def _blocked(
    rng: np.random.Generator, row: tuple[str, ...], shuffled: dict, practice: int, n: int, repeats: int
) -> list[dict]:
    """``repeats`` passes over the row, one block per controller each: its practice trials, then
    its next n / repeats measured trials."""
    per_block = n // repeats
    items: list[dict] = []
    block = 0
    for repeat in range(repeats):
        for controller in row:
            for _ in range(practice):
                seed = int(rng.integers(0, 2**31 - 1))
                items.append({"controller": controller, "seed": seed, "practice": True, "block": block})
            for seed in shuffled[controller][repeat * per_block : (repeat + 1) * per_block]:
                items.append({"controller": controller, "seed": seed, "practice": False, "block": block})
            block += 1
    return items


def with_race(plan: dict, race: str) -> dict:
    """``plan`` whose every trial races ``race`` (checked by ``app.race.players.parse_live_race``):
    the items get a ``race`` key unless it is 'human', the two-robot race of every plan."""
    if race != "human":
        for item in plan["trials"]:
            item["race"] = race
    return plan


def protocol_plan(protocol, version: int, number: int, seed: int) -> dict:
    """The plan of participant ``number`` under a protocol (``app.study.protocol.Protocol``),
    naming its stored ``version``."""
    return {**protocol.plan(number, seed), "protocol_version": version}

"""Counterbalancing designs: the order in which a participant meets the controllers.

A *row* is one order of the k controllers (their indices 0..k-1). Participant n gets row
n mod (number of rows). ``rotation`` is the cyclic Latin square (k rows: 0 1 2, 1 2 0, 2 0 1;
every controller once in every position, but 1 always follows 0): the plans of a server without a
protocol file. ``williams`` is a Williams design, a Latin square balanced for first-order
carry-over: every ordered pair of distinct controllers is adjacent equally often over the rows
(k rows for even k; for odd k no such square exists, so the k rows and their mirror images,
2k rows). For two controllers both are AB, BA.
"""

from __future__ import annotations

COUNTERBALANCING = ("williams", "rotation")
"""The designs a protocol may name."""


def rotation_rows(k: int) -> list[list[int]]:
    """The cyclic Latin square of order ``k``: row i is i, i+1, ..., i-1 (mod k)."""
    if k < 1:
        raise ValueError("a design needs at least one controller")
    return [[(i + j) % k for j in range(k)] for i in range(k)]


def williams_rows(k: int) -> list[list[int]]:
    """A Williams design of order ``k``: k rows (even k) or 2k rows (odd k).

    The first row is 0, 1, k-1, 2, k-2, 3, ... (the zig-zag of Williams 1949); row i adds i to
    every entry mod k. For odd k each of those rows is followed by its mirror image.
    """
    if k < 1:
        raise ValueError("a design needs at least one controller")
    first = [0]
    low, high = 1, k - 1
    while len(first) < k:
        first.append(low)
        low += 1
        if len(first) < k:
            first.append(high)
            high -= 1
    rows = [[(entry + i) % k for entry in first] for i in range(k)]
    if k % 2 == 1 and k > 1:
        rows += [list(reversed(row)) for row in rows]
    return rows


def design_rows(counterbalancing: str, k: int) -> list[list[int]]:
    """The rows of the named design (``COUNTERBALANCING``) for ``k`` controllers."""
    if counterbalancing == "williams":
        return williams_rows(k)
    if counterbalancing == "rotation":
        return rotation_rows(k)
    raise ValueError(
        f"unknown counterbalancing {counterbalancing!r}; use one of {', '.join(COUNTERBALANCING)}"
    )


def order_for(
    number: int, controllers: tuple[str, ...], counterbalancing: str = "rotation"
) -> tuple[str, ...]:
    """The controllers in the order of participant ``number`` (0-based): row number mod rows."""
    rows = design_rows(counterbalancing, len(controllers))
    return tuple(controllers[i] for i in rows[number % len(rows)])

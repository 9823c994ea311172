"""Counterbalancing designs, checked by their defining properties and a published square."""

from collections import Counter
from itertools import permutations

import pytest

from app.study.designs import order_for, rotation_rows, williams_rows


@pytest.mark.parametrize("k", range(2, 7))
def test_williams_rows_are_latin_and_balanced_for_first_order_carry_over(k):
    rows = williams_rows(k)
    assert len(rows) == (k if k % 2 == 0 else 2 * k)
    for row in rows:  # every controller once per row
        assert sorted(row) == list(range(k))
    for column in zip(*rows, strict=True):  # ... and equally often in every column
        assert Counter(column) == {c: len(rows) // k for c in range(k)}
    adjacent = Counter((a, b) for row in rows for a, b in zip(row, row[1:], strict=False))
    expected = 1 if k % 2 == 0 else 2
    assert adjacent == {pair: expected for pair in permutations(range(k), 2)}


def test_williams_square_of_four_is_the_published_one():
    # The classic 4 x 4 Williams square (e.g. Williams 1949; ABDC BCAD CDBA DACB)
    letters = ["".join("ABCD"[i] for i in row) for row in williams_rows(4)]
    assert letters == ["ABDC", "BCAD", "CDBA", "DACB"]


def test_williams_of_three_is_the_six_orders():
    assert sorted(map(tuple, williams_rows(3))) == sorted(permutations(range(3)))


def test_the_rotation_is_not_carry_over_balanced_for_three():
    # the cyclic square: B always follows A; that is why protocol files default to Williams
    adjacent = Counter((a, b) for row in rotation_rows(3) for a, b in zip(row, row[1:], strict=False))
    assert adjacent[(0, 1)] == 2 and adjacent[(1, 0)] == 0


def test_two_controllers_alternate_ab_ba_under_either_design():
    for design in ("williams", "rotation"):
        orders = [order_for(n, ("a", "b"), design) for n in range(4)]
        assert orders == [("a", "b"), ("b", "a"), ("a", "b"), ("b", "a")]


def test_participant_n_gets_row_n_mod_rows():
    three = ("a", "b", "c")
    assert [order_for(n, three, "williams") for n in (0, 5, 6, 11)] == [
        ("a", "b", "c"),
        ("b", "a", "c"),  # row 5: the mirror of row 2 (c a b)
        ("a", "b", "c"),
        ("b", "a", "c"),
    ]
    with pytest.raises(ValueError, match="unknown counterbalancing 'latin'"):
        order_for(0, three, "latin")

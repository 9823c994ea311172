"""Any change of a pinned trial's outcome, length, time or final gap fails here (see pinned.py)."""

import json

from tests.race.pinned import CONTROLLERS, OPPONENTS, SEEDS, TABLE, current_rows, differences
from tests.support.mutation import under_mutation


def test_the_pinned_table_covers_every_cell():
    rows = json.loads(TABLE.read_text())["rows"]
    cells = {(r["opponent"], r["controller"]) for r in rows}
    assert cells == {(o, c) for o in OPPONENTS for c in CONTROLLERS}
    assert len(rows) == len(cells) * len(SEEDS)


def test_results_are_as_pinned():
    seeds = SEEDS if not under_mutation() else SEEDS[:2]
    pinned = [row for row in json.loads(TABLE.read_text())["rows"] if row["seed"] in seeds]
    moved = differences(pinned, current_rows(seeds))
    assert not moved, "results moved (regenerate with `make pinned` if that is a decision):\n" + "\n".join(
        moved
    )


def test_a_moved_result_is_reported():
    rows = json.loads(TABLE.read_text())["rows"][:2]
    changed = [dict(rows[0], final_gap=rows[0]["final_gap"] + 1e-5), dict(rows[1])]
    assert len(differences(rows, changed)) == 1
    assert differences(rows, rows) == []
    assert differences(rows, [dict(rows[0], outcome="overtaken"), rows[1]])

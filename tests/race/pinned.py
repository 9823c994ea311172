"""The pinned regression table: outcome, time and final gap of fixed seeds per opponent and controller.

``tests/race/test_pinned.py`` fails on any change of any row, so a changed result is a decision,
not an accident. After such a decision, regenerate the table and commit it with the change:

    .venv/bin/python -m tests.race.pinned --write      (or: make pinned)

and say in the commit why the results moved. Without ``--write`` it prints the rows that differ.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from app.race.players import Workshop, parse_opponent
from app.race.trial import Trial
from controllers.config import Settings
from controllers.human import InputScript

TABLE = Path(__file__).with_name("pinned_outcomes.json")
OPPONENTS = ("level0", "level1", "level2", "random", "greedy", "scripted")
CONTROLLERS = ("conventional", "mixed", "safe")
SEEDS = tuple(range(5))
GAP_TOLERANCE_M = 1e-6
"""Final gaps may differ by this much [m] (another BLAS or the interpreted MPC round differently)."""


def weaving_script(seed: int) -> InputScript:
    """A human-style driver: full throttle, weaving across the track, a brake tap every 9 s."""
    t = np.arange(0.0, 60.0, 0.1)
    steering = 0.7 * np.sin(2 * np.pi * t / (5.0 + seed) + seed)
    brake = ((t % 9.0) < 0.6).astype(float)
    return InputScript(t, steering, np.ones_like(t), brake)


def run_row(workshop: Workshop, opponent: str, controller: str, seed: int) -> dict:
    """One trial's pinned summary."""
    scripted = opponent == "scripted"
    driver = workshop.opponent(
        parse_opponent("scripted:weave" if scripted else opponent),
        script=weaving_script(seed) if scripted else None,
    )
    result = Trial(workshop.settings, ego=workshop.ego(controller), opponent=driver, seed=seed).run()
    return {
        "opponent": opponent,
        "controller": controller,
        "seed": seed,
        "outcome": result.outcome,
        "steps": result.steps,
        "time_s": round(result.time_s, 9),
        "final_gap": round(result.final_gap, 9),
    }


def current_rows(seeds: tuple[int, ...] = SEEDS) -> list[dict]:
    """The table's rows (of ``seeds``) from the code as it is, with the default settings."""
    workshop = Workshop(Settings())
    return [
        run_row(workshop, opponent, controller, seed)
        for opponent in OPPONENTS
        for controller in CONTROLLERS
        for seed in seeds
    ]


def differences(pinned: list[dict], current: list[dict]) -> list[str]:
    """One line per row that moved (outcome, steps or time exactly; gap beyond the tolerance)."""
    out = []
    if len(pinned) != len(current):
        out.append(f"{len(pinned)} pinned rows, {len(current)} now")
    for old, new in zip(pinned, current, strict=False):
        key = {k: old[k] for k in ("opponent", "controller", "seed")}
        same_key = key == {k: new[k] for k in key}
        same = (
            same_key
            and all(old[k] == new[k] for k in ("outcome", "steps", "time_s"))
            and abs(old["final_gap"] - new["final_gap"]) <= GAP_TOLERANCE_M
        )
        if not same:
            out.append(f"{json.dumps(old)} -> {json.dumps(new)}")
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--write", action="store_true", help=f"rewrite {TABLE.name} from the current code")
    args = parser.parse_args(argv)
    rows = current_rows()
    if args.write:
        lines = ",\n".join("  " + json.dumps(row) for row in rows)
        TABLE.write_text('{"settings": "defaults",\n "rows": [\n' + lines + "\n]}\n")
        print(f"wrote {len(rows)} rows to {TABLE}")
        return 0
    moved = differences(json.loads(TABLE.read_text())["rows"], rows)
    print("\n".join(moved) if moved else f"all {len(rows)} rows as pinned")
    return 1 if moved else 0


if __name__ == "__main__":
    sys.exit(main())

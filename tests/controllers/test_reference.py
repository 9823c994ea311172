"""Every decision of 108 real traced trials (and 18 on the forced numpy path), replayed through the
independent reference.

The trials run in-process on the real engine (C game when gcc is there, compiled MPC), six
opponent kinds x both controllers x 9 seeds; each trial's trace is read as a consumer would
read it, and at each of its decisions the reference (``tests/reference/decision.py``, which
imports nothing from the product) gets only the two states and the opponent's real positions,
keeps its own belief, P_c and predictions from decision to decision, and must agree with the
controller on everything the trace says it decided.
"""

from __future__ import annotations

import numpy as np
import pytest

from app.race.players import Workshop, parse_opponent
from app.race.trace import decision_line, step_line
from app.race.trial import Trial
from controllers.config import Settings
from controllers.levelk import GameModel
from controllers.trajectories import CandidateLibrary
from tests.race.pinned import weaving_script
from tests.reference.decision import DECISION_STEPS, WINDOW, ReferenceEgo
from tests.support.mutation import under_mutation

SETTINGS = Settings()
OPPONENTS = ("level0", "level1", "level2", "random", "greedy", "scripted")
SEEDS = range(9)
POINTS_ATOL = 1e-9  # m: the reference solves each quintic on its own, so rounding differs


def traced_trial(workshop: Workshop, opponent: str, controller: str, seed: int) -> list[dict]:
    """The trial's trace lines (decision lines before their step's line)."""
    spec = parse_opponent("scripted:weave" if opponent == "scripted" else opponent)
    script = weaving_script(seed) if opponent == "scripted" else None
    trial = Trial(
        SETTINGS, ego=workshop.ego(controller), opponent=workshop.opponent(spec, script=script), seed=seed
    )
    lines: list[dict] = []
    before = [trial.ego, trial.opponent]

    def record(step):
        if step.ego_action.decision is not None:
            lines.append(decision_line(step.ego_action.decision, ego=before[0], opponent=before[1]))
        lines.append(step_line(step))
        before[:] = [step.ego, step.opponent]

    trial.run(on_step=record)
    return lines


def compare_trial(lines: list[dict], controller: str) -> int:
    """Replay one trace through the reference; returns the number of decisions compared."""
    decisions = [line for line in lines if line["type"] == "decision"]
    steps = [line for line in lines if line["type"] == "step"]
    # the opponent's position at the start of every step: the first decision's state, then each step's end
    path = np.array([decisions[0]["opponent"][:2]] + [line["opponent"][:2] for line in steps])
    assert [d["step"] for d in decisions] == list(range(0, len(steps), DECISION_STEPS))
    # every MPC solve of both robots converged (no fallback), as the results in app/race/README.md say
    for line in steps:
        assert line["ego_mpc"]["status"] == "ok", line["step"]
        assert line["opponent_mpc"] is None or line["opponent_mpc"]["status"] == "ok", line["step"]
    reference = ReferenceEgo(mixing=controller == "mixed")
    for line in decisions:
        k = line["step"]
        assert line["opponent"][:2] == path[k].tolist()
        want = reference.decide(line["ego"], line["opponent"], path[k - WINDOW : k] if k else path[:0])
        where = f"step {k}"
        assert line["ego_choices"] == want.ego_choices, where
        assert line["opponent_choices"] == want.opponent_choices, where
        if want.distances is None:
            assert line["distances"] is None and line["matched"] is None, where
        else:
            assert np.allclose(line["distances"], want.distances, rtol=0, atol=1e-9), where
            assert line["matched"] == want.matched, where
        assert np.allclose(line["belief"], want.belief, rtol=0, atol=1e-12), where
        assert (line["k_star"], line["k_fail"]) == (want.k_star, want.k_fail), where
        assert (line["best_level"], line["fail_safe_level"]) == (want.k_star + 1, want.k_fail + 1), where
        assert abs(line["potential"] - want.potential) <= 1e-12, where
        for name in ("best", "fail_safe", "mixed", "predicted"):
            assert np.allclose(line[name], getattr(want, name), rtol=0, atol=POINTS_ATOL), (where, name)
    return len(decisions)


@pytest.fixture(scope="module")
def workshop() -> Workshop:
    return Workshop(SETTINGS)


@pytest.mark.parametrize("controller", ["conventional", "mixed"])
@pytest.mark.parametrize("opponent", OPPONENTS)
def test_every_decision_matches_the_reference(workshop, opponent, controller):
    compared = 0
    levels_seen: set[int] = set()
    seeds = SEEDS if not under_mutation() else SEEDS[:3]
    for seed in seeds:
        lines = traced_trial(workshop, opponent, controller, seed)
        compared += compare_trial(lines, controller)
        estimates = [line["k_star"] for line in lines if line["type"] == "decision"]
        levels_seen |= set(estimates)
    assert compared >= len(seeds) * 3  # every trial decides at least at 0, 1 and 2 s
    if opponent.startswith("level"):  # the estimate reaches the opponent's level
        assert int(opponent[-1]) in levels_seen


@pytest.fixture(scope="module")
def numpy_workshop() -> Workshop:
    """A workshop whose game is forced onto the numpy path (what a machine without gcc runs)."""
    workshop = Workshop(SETTINGS)
    library = CandidateLibrary(SETTINGS.trajectory, SETTINGS.trial.dt)
    workshop.model = GameModel(library, SETTINGS, compiled="no")
    assert not workshop.model.compiled
    return workshop


@pytest.mark.parametrize("opponent", OPPONENTS)
def test_the_numpy_path_matches_the_reference_too(numpy_workshop, opponent):
    for seed in range(3 if not under_mutation() else 1):
        compare_trial(traced_trial(numpy_workshop, opponent, "mixed", seed), "mixed")

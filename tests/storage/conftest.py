"""Fixtures for the storage tests: a Store on a real SQLite file in tmp_path, and telemetry rows."""

from __future__ import annotations

from collections.abc import Callable, Iterator
from pathlib import Path

import pytest

from app.storage.store import Store

PLAN = {
    "seed": 11,
    "practice_count": 1,
    "trials_per_controller": 1,
    "first": "conventional",
    "trials": [
        {"index": 0, "controller": "mixed", "seed": 101, "practice": True},
        {"index": 1, "controller": "conventional", "seed": 102, "practice": False},
        {"index": 2, "controller": "mixed", "seed": 103, "practice": False},
    ],
}

TRIAL_ARGS = {
    "plan_index": 1,
    "practice": False,
    "controller": "mixed",
    "opponent_kind": "human",
    "seed": 102,
    "settings": {"mixing": {"pc_lim": 1.0, "pc_step": 0.1}, "sim": {"dt": 0.2}},
    "code_version": "0.1.0+test",
    "input_source": "browser",
}


def _tick(step: int) -> dict:
    t = 0.2 * (step + 1)
    return {
        "step": step,
        "t": t,
        "ego_x": 0.1 * step,
        "ego_y": -0.05,
        "ego_theta": 0.01 * step,
        "ego_v": 0.5,
        "ego_w": -0.02,
        "opponent_x": 0.1 * step - 0.7,
        "opponent_y": 0.3,
        "opponent_theta": 0.0,
        "opponent_v": 0.55,
        "opponent_w": 0.03,
        "steering": 0.25,
        "throttle": 0.8,
        "brake": 0.0,
        "input_seq": 1000 + step,
        "input_age_s": 0.04,
        "input_stale": step % 10 == 0,
        "ego_mpc_status": "ok" if step % 7 else "fallback_shift",
        "opponent_mpc_status": None,
        "ego_solve_us": 850.0 + step,
        "lateness_s": 0.001 * (step % 3),
    }


def _decision(step: int) -> dict:
    return {
        "step": step,
        "t": 0.2 * step,
        "belief": [0.2, 0.3, 0.5],
        "potential": 0.1 * (step % 5),
        "estimated_level": 2,
        "fail_level": 1,
        "best_level": 3,
        "fail_safe_level": 2,
        "best": [[0.0, 0.1], [0.2, 0.1]],
        "fail_safe": [[0.0, 0.0], [0.2, -0.1]],
        "mixed": [[0.0, 0.09], [0.2, 0.08]],
        "predicted": [[[0.0, 0.3], [0.1, 0.3]], [[0.0, 0.3], [0.1, 0.35]], [[0.0, 0.3], [0.1, 0.4]]],
    }


@pytest.fixture
def tick() -> Callable[[int], dict]:
    """A complete tick row for a step (values a function of the step)."""
    return _tick


@pytest.fixture
def decision() -> Callable[[int], dict]:
    """A complete decision row for a step."""
    return _decision


@pytest.fixture
def db_path(tmp_path: Path) -> Path:
    return tmp_path / "data" / "racelab.sqlite"


@pytest.fixture
def store(db_path: Path) -> Iterator[Store]:
    store = Store(db_path)
    yield store
    store.close()


@pytest.fixture
def participant(store: Store) -> str:
    """Id of a participant with PLAN, created in ``store``."""
    store.create_participant("P01", plan=PLAN)
    return "P01"


@pytest.fixture
def plan() -> dict:
    """A participant's plan as the server would make it."""
    return {**PLAN, "trials": [dict(entry) for entry in PLAN["trials"]]}


@pytest.fixture
def trial_args() -> dict:
    """Keyword arguments of ``start_trial`` other than the participant."""
    return {**TRIAL_ARGS}

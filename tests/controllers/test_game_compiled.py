"""The level-K game in C against the numpy reference: the same numbers bit for bit, and the fallback."""

from __future__ import annotations

import logging
import math
import shutil

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from controllers import game_compiled
from controllers.config import Settings
from controllers.kinematics import RobotState
from controllers.levelk import GameModel, play, play_numpy, solve_levels
from controllers.trajectories import CandidateLibrary

HAVE_GCC = shutil.which("gcc") is not None
"""Without gcc the C game's tests skip (and fail a CI run); the fallback's test runs everywhere."""

SETTINGS = Settings()


@pytest.fixture(scope="module", autouse=True)
def cache_dir(tmp_path_factory):
    """The game library of this module is built once into a fresh cache."""
    path = tmp_path_factory.mktemp("game_cache")
    with pytest.MonkeyPatch.context() as patch:
        patch.setenv("RACELAB_CACHE_DIR", str(path))
        yield path


def model(compiled: str, settings: Settings = SETTINGS) -> GameModel:
    return GameModel(CandidateLibrary(settings.trajectory, settings.trial.dt), settings, compiled=compiled)


@pytest.fixture(scope="module")
def native() -> GameModel:
    if not HAVE_GCC:
        pytest.skip("gcc not found: the C game cannot be built")
    m = model("yes")
    assert m.compiled
    return m


def random_state(rng: np.random.Generator, x: float, v_max: float) -> RobotState:
    """A state on the track, with the corner cases of a race mixed in: exact cap speed, zero
    heading, standing still, a lateral target's y, -0.0."""
    kind = rng.integers(6)
    state = [x, rng.uniform(0.65, 2.35), rng.uniform(-0.6, 0.6), rng.uniform(0, v_max)]
    state += [rng.uniform(-1, 1), rng.uniform(-0.5, 0.5)]
    if kind == 1:
        state[2:] = [0.0, v_max, 0.0, 0.0]
    elif kind == 2:
        state[3] = 0.0
    elif kind == 3:
        state[1], state[2] = float(rng.choice([1.0, 1.5, 2.0])), -0.0
    elif kind == 4:
        state[2] = float(rng.uniform(-math.pi, math.pi))
    return RobotState(*(float(v) for v in state))


def assert_same_game(a, b) -> None:
    assert a.features.tobytes() == b.features.tobytes()
    assert a.reward.tobytes() == b.reward.tobytes()
    assert a.boundary.tobytes() == b.boundary.tobytes()
    assert a.opponent_choice == b.opponent_choice and a.ego_choice == b.ego_choice


def test_compiled_game_equals_numpy_bit_for_bit_on_random_states(native):
    rng = np.random.default_rng(2024)
    for _ in range(3000):
        x = rng.uniform(0, 40)
        ego = random_state(rng, x, SETTINGS.ego.v_max)
        opponent = random_state(rng, x - rng.uniform(-0.5, 2.5), SETTINGS.opponent.v_max)
        for e, o in ((ego, opponent), (opponent, ego)):  # the ego's and the opponent's view
            assert_same_game(play(native, ego=e, opponent=o), play_numpy(native, ego=e, opponent=o))


finite = st.floats(-1e3, 1e3, allow_nan=False)


@settings(max_examples=200, deadline=None)
@given(ego=st.tuples(*[finite] * 6), opponent=st.tuples(*[finite] * 6))
def test_compiled_game_equals_numpy_for_any_finite_state(native, ego, opponent):
    e, o = RobotState(*ego), RobotState(*opponent)
    assert_same_game(play(native, ego=e, opponent=o), play_numpy(native, ego=e, opponent=o))


@settings(max_examples=300, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), grid=st.sampled_from([1e-9, 1e-3, 0.25, 1.0]))
def test_compiled_levels_keep_the_tie_rule(native, seed, grid):
    """Products on a coarse grid make many exact ties: the C choices equal solve_levels' (lowest index)."""
    rng = np.random.default_rng(seed)
    out = np.round(rng.normal(scale=2.0, size=native.reward_map.shape[0]) / grid) * grid
    reward, opponent, ego = native._native.levels(out)
    expected = native.reward_from_products(out)
    assert reward.tobytes() == expected.tobytes()
    assert (opponent, ego) == solve_levels(expected)


def test_compiled_levels_with_nan_match_numpy(native):
    native = model("yes")  # a model of its own: this test sees its buffers built (mutmut's selection)
    out = np.ones(native.reward_map.shape[0])
    out[[3, 7]] = math.nan
    reward, opponent, ego = native._native.levels(out)
    expected = native.reward_from_products(out)
    np.testing.assert_array_equal(reward, expected)  # NaN where numpy has NaN
    assert (opponent, ego) == solve_levels(expected)


def test_compiled_game_with_other_settings(native):
    """Other grids, weights and horizons: the C code is generic in its dimensions."""
    s = SETTINGS.with_overrides(
        [
            "trajectory.accelerations=[-0.1, -0.05, 0.0, 0.05, 0.1]",
            "trajectory.lateral_targets=[0.9, 1.5, 2.1, 1.2]",
            "reward.block=0.7",
            "reward.track_width=0.25",
            "trajectory.horizon_s=6.0",
        ]
    )
    c, n = model("yes", s), model("no", s)
    assert c.compiled and not n.compiled
    rng = np.random.default_rng(5)
    for _ in range(300):
        x = rng.uniform(0, 40)
        e, o = random_state(rng, x, s.ego.v_max), random_state(rng, x - rng.uniform(0, 2), s.opponent.v_max)
        assert_same_game(play(c, ego=e, opponent=o), play(n, ego=e, opponent=o))


def test_the_library_is_cached_and_reused(native, cache_dir, monkeypatch):
    assert game_compiled.library_path().exists() and game_compiled.library_path().parent == cache_dir

    def no_build(path):
        raise AssertionError("the cached library should have been reused")

    monkeypatch.setattr(game_compiled, "build", no_build)
    assert model("yes").compiled


def test_without_gcc_the_numpy_path_runs(monkeypatch, tmp_path, caplog):
    monkeypatch.setenv("RACELAB_CACHE_DIR", str(tmp_path))  # empty: nothing cached
    monkeypatch.setattr(shutil, "which", lambda name: None)
    fallback = model("auto")
    assert not fallback.compiled
    with pytest.raises(RuntimeError, match="compiled='yes'"):
        model("yes")
    reference = model("no")
    e, o = RobotState(0.0, 1.5, 0.0, 0.5), RobotState(-1.0, 1.0, 0.0, 0.5)
    assert_same_game(play(fallback, ego=e, opponent=o), play(reference, ego=e, opponent=o))

    def broken(path):
        raise RuntimeError("gcc failed (1)")

    monkeypatch.setattr(shutil, "which", lambda name: "/usr/bin/gcc")
    monkeypatch.setattr(game_compiled, "build", broken)
    with caplog.at_level(logging.WARNING, logger="controllers.levelk"):
        assert not model("auto").compiled
    assert [r.getMessage() for r in caplog.records if r.name == "controllers.levelk"] == [
        "level-K game in C unavailable (gcc failed (1)); using numpy"
    ]
    with pytest.raises(ValueError, match=r"^compiled must be 'auto', 'yes' or 'no', got 'maybe'$"):
        model("maybe")


def test_auto_builds_the_c_game_when_gcc_is_there(native):
    assert model("auto").compiled  # gcc on PATH (the native fixture skips without it)


def test_shared_game_of_one_step(native):
    """The ego and a level-K opponent deciding at one step share one game object."""
    e, o = RobotState(0.0, 1.5, 0.0, 0.5), RobotState(-1.0, 1.0, 0.0, 0.5)
    first = native.play(e, o)
    assert native.play(e, o) is first
    assert native.play(RobotState(0.0, 1.5, 0.0, 0.5), o) is not first  # equal, but another state
    native.forget()
    assert native.play(e, o) is not first

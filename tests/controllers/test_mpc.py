"""Tracking MPC: exact tracking, limits as invariants, compiled == interpreted == Opti, fallbacks."""

from __future__ import annotations

import logging
import math
import os
import shutil
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from controllers import mpc, mpc_compiled
from controllers.config import MpcConfig, RobotLimits, TrackConfig
from controllers.kinematics import arc_step

DT = 0.2
LIMITS = RobotLimits(v_max=0.6, w_max=1.0)
TRACK = TrackConfig()
N = MpcConfig().horizon
HAVE_GCC = shutil.which("gcc") is not None
needs_gcc = pytest.mark.skipif(not HAVE_GCC, reason="gcc not found: the generated-C solver cannot be built")


@pytest.fixture(scope="module", autouse=True)
def cache_dir(tmp_path_factory):
    """Every compiled solver of this module is built once into a fresh cache."""
    path = tmp_path_factory.mktemp("mpc_cache")
    old = os.environ.get("RACELAB_CACHE_DIR")
    os.environ["RACELAB_CACHE_DIR"] = str(path)
    yield path
    if old is None:
        del os.environ["RACELAB_CACHE_DIR"]
    else:
        os.environ["RACELAB_CACHE_DIR"] = old


def make(compiled: str = "no", **changes) -> mpc.MpcTracker:
    return mpc.MpcTracker(limits=LIMITS, track=TRACK, config=MpcConfig(compiled=compiled, **changes), dt=DT)


VARIANTS = ["no", pytest.param("yes", marks=needs_gcc)]


@pytest.fixture(scope="module")
def interpreted() -> mpc.MpcTracker:
    return make("no")


@pytest.fixture(scope="module")
def auto() -> mpc.MpcTracker:
    return make("auto")


@pytest.fixture(scope="module")
def compiled() -> mpc.MpcTracker:
    if not HAVE_GCC:
        pytest.skip("gcc not found: the generated-C solver cannot be built")
    return make("yes")


def straight(x0: float = 0.0, y: float = 1.5, v: float = 0.5, theta: float = 0.0):
    """Reference along heading theta at speed v from (x0, y): states 1..N and inputs 0..N-1."""
    s = v * DT * np.arange(1, N + 1)
    x_ref = np.column_stack([x0 + s * math.cos(theta), y + s * math.sin(theta), np.full(N, theta)])
    return x_ref, np.tile([v, 0.0], (N, 1))


def lane_change(x0: float, y0: float, y1: float, v: float = 0.5):
    """A smooth lateral move (cosine blend over the horizon) with consistent headings and rates."""
    t = DT * np.arange(1, N + 1)
    span = N * DT
    y = y0 + (y1 - y0) * 0.5 * (1 - np.cos(math.pi * t / span))
    yd = (y1 - y0) * 0.5 * math.pi / span * np.sin(math.pi * t / span)
    ydd = (y1 - y0) * 0.5 * (math.pi / span) ** 2 * np.cos(math.pi * t / span)
    theta = np.arctan2(yd, v)
    w = v * ydd / (v**2 + yd**2)
    return np.column_stack([x0 + v * t, y, theta]), np.column_stack([np.hypot(v, yd), w])


def random_problems(seed: int, count: int):
    rng = np.random.default_rng(seed)
    for _ in range(count):
        state = np.array([rng.uniform(-1, 1), rng.uniform(1.0, 2.0), rng.uniform(-0.4, 0.4)])
        x_ref, u_ref = lane_change(state[0], state[1] + rng.uniform(-0.1, 0.1), rng.uniform(0.9, 2.1))
        u_ref[:, 0] *= rng.uniform(0.6, 1.3)
        yield state, x_ref, u_ref


def rollout(state, inputs):
    states = [tuple(state)]
    for v, w in inputs:
        states.append(arc_step(*states[-1], v, w, DT))
    return np.array(states)


@pytest.mark.parametrize("variant", VARIANTS)
def test_straight_reference_from_on_reference_start_is_tracked_exactly(variant):
    tracker = make(variant)
    x_ref, u_ref = straight()
    result = tracker.track([0.0, 1.5, 0.0], x_ref=x_ref, u_ref=u_ref)
    assert result.ok and result.status == "ok"
    assert result.u == pytest.approx((0.5, 0.0), abs=1e-4)
    np.testing.assert_allclose(result.inputs, u_ref, atol=1e-4)
    np.testing.assert_allclose(result.predicted[0], [0.0, 1.5, 0.0], atol=1e-12)
    np.testing.assert_allclose(result.predicted[1:], x_ref, atol=1e-4)
    assert result.predicted.shape == (N + 1, 3) and result.inputs.shape == (N, 2)
    assert tracker.compiled == (variant == "yes")


def test_predicted_states_follow_the_unicycle(interpreted):
    interpreted.reset()
    x_ref, u_ref = lane_change(0.0, 1.5, 2.0)
    result = interpreted.track([0.0, 1.5, 0.0], x_ref=x_ref, u_ref=u_ref)
    assert result.ok
    # RK4 against the exact arc: |w dt| <= 0.2, so the difference is far below a millimetre.
    np.testing.assert_allclose(result.predicted, rollout([0.0, 1.5, 0.0], result.inputs), atol=1e-5)


def test_unwrap_reference_follows_the_current_heading():
    theta_ref = np.array([math.pi - 0.01, -math.pi + 0.01, -math.pi + 0.03, math.pi - 0.02])
    unwrapped = mpc.unwrap_reference(-math.pi + 0.02, theta_ref)
    np.testing.assert_allclose(
        unwrapped, [-math.pi - 0.01, -math.pi + 0.01, -math.pi + 0.03, -math.pi - 0.02], atol=1e-12
    )
    np.testing.assert_allclose(mpc.unwrap_reference(4 * math.pi, [0.1]), [4 * math.pi + 0.1])


@pytest.mark.parametrize("variant", VARIANTS)
def test_heading_near_pi_is_not_a_2pi_error(variant):
    """Driving along -x, the atan2 references flip between +pi and -pi: no spin."""
    tracker = make(variant)
    x_ref, u_ref = straight(x0=5.0, theta=math.pi)
    x_ref[::2, 2] = -math.pi + 1e-9  # as atan2 returns them, alternating sign
    result = tracker.track([5.0, 1.5, math.pi - 1e-9], x_ref=x_ref, u_ref=u_ref)
    assert result.ok
    assert result.u == pytest.approx((0.5, 0.0), abs=1e-4)


def check_invariants(result: mpc.MpcResult) -> None:
    tol = 1e-6
    assert result.inputs.shape == (N, 2) and result.predicted.shape == (N + 1, 3)
    assert np.isfinite(result.inputs).all() and np.isfinite(result.predicted).all()
    assert all(math.isfinite(x) for x in result.u)
    assert result.u == (result.inputs[0, 0], result.inputs[0, 1])
    v, w = result.inputs[:, 0], result.inputs[:, 1]
    assert np.all(v >= -tol) and np.all(v <= LIMITS.v_max + tol)
    assert np.all(np.abs(w) <= LIMITS.w_max + tol)
    if result.ok:
        y = result.predicted[1:, 1]
        assert np.all(y >= TRACK.y_min - tol) and np.all(y <= TRACK.y_max + tol)


unit = st.floats(0.0, 1.0, allow_nan=False)


@settings(max_examples=50, deadline=None)
@given(
    state=st.tuples(st.floats(-5, 5), st.floats(TRACK.y_min, TRACK.y_max), st.floats(-math.pi, math.pi)),
    forward=st.lists(unit, min_size=N, max_size=N),
    lateral=st.lists(st.floats(0.0, 3.0), min_size=N, max_size=N),
    heading=st.lists(st.floats(-math.pi, math.pi), min_size=N, max_size=N),
    speed=st.lists(st.floats(-0.5, 1.5), min_size=N, max_size=N),
    rate=st.lists(st.floats(-2.0, 2.0), min_size=N, max_size=N),
)
def test_limits_hold_for_any_state_and_reference(auto, state, forward, lateral, heading, speed, rate):
    """Random (also infeasible) references: bounds always hold, track bounds when the solve is ok."""
    tracker = auto
    tracker.reset()
    x_ref = np.column_stack([state[0] + np.cumsum(forward) * 0.3 - 0.1, lateral, heading])
    u_ref = np.column_stack([speed, rate])
    result = tracker.track(state, x_ref=x_ref, u_ref=u_ref)
    check_invariants(result)
    # The next step (warm-started, or a fallback) keeps the invariants too.
    check_invariants(tracker.track(result.predicted[1], x_ref=x_ref, u_ref=u_ref))


@needs_gcc
def test_compiled_and_interpreted_agree(compiled, interpreted):
    assert compiled.compiled and not interpreted.compiled
    for tracker in (compiled, interpreted):
        tracker.reset()
    for state, x_ref, u_ref in random_problems(seed=1, count=6):
        a = compiled.track(state, x_ref=x_ref, u_ref=u_ref)
        b = interpreted.track(state, x_ref=x_ref, u_ref=u_ref)
        assert a.ok and b.ok
        assert a.u == pytest.approx(b.u, abs=1e-5)
        np.testing.assert_allclose(a.predicted, b.predicted, atol=1e-5)
        assert a.iterations == b.iterations


@needs_gcc
def test_compiled_acceptance_in_c_matches_the_python_rules():
    """checked_call's verdict and warm-start copy are the interpreted path's rules, applied in C."""
    tracker = make("yes", max_iter=3)  # some solves stop short and must be rejected
    native, tol = tracker._native, MpcConfig().tolerance
    verdicts = []
    for state, x_ref, u_ref in random_problems(seed=3, count=40):
        result = tracker.track(state, x_ref=x_ref, u_ref=u_ref)
        out = native.out
        expected = bool(np.isfinite(out).all()) and mpc.kkt_converged(out[-3:], tol)
        assert (result.status == "ok") == expected
        if expected:
            np.testing.assert_array_equal(native.inp[tracker._guess], out[: 5 * N])
        verdicts.append(expected)
    assert any(verdicts) and not all(verdicts)


def test_opti_baseline_agrees_with_mpc(interpreted):
    opti = mpc.OptiTracker(limits=LIMITS, track=TRACK, config=MpcConfig(), dt=DT)
    assert not opti.compiled
    interpreted.reset()
    for state, x_ref, u_ref in random_problems(seed=2, count=4):
        a = opti.track(state, x_ref=x_ref, u_ref=u_ref)
        b = interpreted.track(state, x_ref=x_ref, u_ref=u_ref)
        assert a.ok and b.ok
        assert a.u == pytest.approx(b.u, abs=1e-3)
    assert opti.counters == {"solves": 4, "failures": 0, "fallback_shift": 0, "fallback_stop": 0}


@pytest.mark.parametrize("variant", VARIANTS)
def test_convergence_check_rejects_an_unconverged_solve(variant):
    state = [0.0, 1.0, 0.0]
    x_ref, u_ref = lane_change(0.0, 1.0, 2.2)
    capped = make(variant, max_iter=1)
    rejected = capped.track(state, x_ref=x_ref, u_ref=u_ref)
    assert not rejected.ok and rejected.iterations == 1
    assert not mpc.kkt_converged(list(capped.last_metrics().values()), MpcConfig().tolerance)
    assert capped.last_metrics()["stationarity"] > 1e-3
    full = make(variant)
    accepted = full.track(state, x_ref=x_ref, u_ref=u_ref)
    assert accepted.ok and 1 < accepted.iterations <= MpcConfig().max_iter
    assert all(value <= MpcConfig().tolerance for value in full.last_metrics().values())


def test_kkt_check_rules():
    tol = 1e-6
    assert mpc.kkt_converged([0.0, 5e-7, 0.0], tol)
    assert not mpc.kkt_converged([2e-6, 0.0, 0.0], tol)  # infeasible
    assert not mpc.kkt_converged([0.0, 2e-6, 0.0], tol)  # not stationary
    assert not mpc.kkt_converged([0.0, 0.0, 0.1], tol)  # multiplier on an inactive bound
    assert not mpc.kkt_converged([math.nan, 0.0, 0.0], tol)


@pytest.mark.parametrize("variant", VARIANTS)
def test_failed_solves_fall_back_to_the_shifted_plan_then_slow_down(variant):
    tracker = make(variant, max_iter=1)
    x_ref, u_ref = straight()
    first = tracker.track([0.0, 1.5, 0.0], x_ref=x_ref, u_ref=u_ref)  # cold start is already optimal
    assert first.ok and first.iterations == 0
    plan = first.inputs
    hard_x, hard_u = lane_change(0.1, 1.0, 2.3)
    state = np.array([0.1, 1.0, 0.3])
    results = [tracker.track(state, x_ref=hard_x, u_ref=hard_u) for _ in range(N + 3)]
    assert [r.status for r in results] == ["fallback_shift"] * (N - 1) + ["fallback_stop"] * 4
    for k, r in enumerate(results[: N - 1]):
        assert not r.ok
        assert r.u == pytest.approx(tuple(plan[k + 1]))
        np.testing.assert_allclose(r.inputs[0], plan[k + 1])
        np.testing.assert_allclose(r.predicted, rollout(state, r.inputs), atol=1e-5)
    speeds = [r.u[0] for r in results[N - 1 :]]
    expected = [max(0.0, plan[-1, 0] - 0.5 * DT * (k + 1)) for k in range(4)]
    assert speeds == pytest.approx(expected)
    assert all(r.u[1] == 0.0 and r.iterations == 1 for r in results[N - 1 :])
    assert tracker.counters == {
        "solves": N + 4,
        "failures": N + 3,
        "fallback_shift": N - 1,
        "fallback_stop": 4,
    }
    for r in results:
        check_invariants(r)


def test_reset_forgets_the_plan_and_a_longer_state_gives_the_speed():
    tracker = make("no", max_iter=1)
    x_ref, u_ref = straight()
    assert tracker.track([0.0, 1.5, 0.0], x_ref=x_ref, u_ref=u_ref).ok
    tracker.reset()
    hard_x, hard_u = lane_change(0.1, 1.0, 2.3)
    stop = tracker.track([0.1, 1.0, 0.3, 0.4, 0.0, 0.0], x_ref=hard_x, u_ref=hard_u)
    assert stop.status == "fallback_stop"
    assert stop.u == pytest.approx((0.4 - 0.5 * DT, 0.0))


@pytest.mark.parametrize("variant", VARIANTS)
@pytest.mark.parametrize("where", ["x_ref", "u_ref"])
def test_non_finite_reference_is_a_failure_not_a_crash(variant, where):
    # The generated code once reported a NaN problem as solved in 0 iterations: both backends
    # must count it as a failure and fall back (no plan yet: the safe slow-down).
    tracker = make(variant)
    x_ref, u_ref = straight()
    (x_ref if where == "x_ref" else u_ref)[2, 1] = math.nan
    result = tracker.track([0.0, 1.5, 0.0], x_ref=x_ref, u_ref=u_ref)
    assert result.status == "fallback_stop" and not result.ok
    assert tracker.counters["failures"] == 1 == tracker.counters["fallback_stop"]
    check_invariants(result)


def test_bad_shapes_and_states_raise(interpreted):
    x_ref, u_ref = straight()
    with pytest.raises(ValueError):
        interpreted.track([0.0, 1.5, 0.0], x_ref=x_ref[:-1], u_ref=u_ref)
    with pytest.raises(ValueError):
        interpreted.track([0.0, math.nan, 0.0], x_ref=x_ref, u_ref=u_ref)


@needs_gcc
def test_compiled_library_is_cached_and_reused(compiled, cache_dir, monkeypatch):
    libraries = sorted(cache_dir.glob("mpc_*.so"))
    assert libraries and not list(cache_dir.glob(".build-*"))  # nothing half-built left behind

    def no_build(*args, **kwargs):
        raise AssertionError("the cached library should have been reused")

    monkeypatch.setattr(mpc_compiled, "build", no_build)
    again = make("yes")
    assert again.compiled and sorted(cache_dir.glob("mpc_*.so")) == libraries
    key = compiled._cache_key()
    assert mpc_compiled.library_path(key) != mpc_compiled.library_path({**key, "dt": 0.1})


def test_compiled_modes_without_gcc(monkeypatch, tmp_path, caplog):
    monkeypatch.setenv("RACELAB_CACHE_DIR", str(tmp_path))  # empty: nothing cached to fall back on
    monkeypatch.setattr(shutil, "which", lambda name: None)
    assert not make("auto").compiled
    with pytest.raises(RuntimeError, match="compiled='yes'"):
        make("yes")

    def broken(*args, **kwargs):
        raise RuntimeError("gcc failed (1)")

    monkeypatch.setattr(shutil, "which", lambda name: "/usr/bin/gcc")
    monkeypatch.setattr(mpc_compiled, "build", broken)
    with caplog.at_level(logging.WARNING, logger="controllers.mpc"):
        tracker = make("auto")
    assert not tracker.compiled and "interpreted" in caplog.text
    with pytest.raises(ValueError):
        make("maybe")


def test_the_library_name_is_fixed_by_the_sources_imported_not_by_the_files_now(monkeypatch):
    """A process keeps the library of the code it runs when the files change under it (a
    checkout during a long sweep once made running workers load a library built from new code)."""
    key = {"horizon": 5}
    before = mpc_compiled.library_path(key)

    def changed(self):
        raise AssertionError(f"{self} read again")

    monkeypatch.setattr(type(Path()), "read_bytes", changed)
    assert mpc_compiled.library_path(key) == before


def test_compiled_libraries_release_the_gil_unless_the_process_keeps_it():
    """Released by default (a Dask worker's threads run beside a solve); kept where asked (the
    live server's race steps)."""
    import ctypes

    from controllers import game_compiled

    if shutil.which("gcc") is None and not game_compiled.library_path().exists():
        pytest.skip("no gcc and no cached library to load")
    game_compiled.load()  # built now if not cached
    path = game_compiled.library_path()
    before = mpc_compiled._KEEP_GIL  # an in-process test server may have set it
    try:
        mpc_compiled.keep_gil(False)
        assert type(mpc_compiled.load_shared(path)) is ctypes.CDLL
        mpc_compiled.keep_gil(True)
        assert type(mpc_compiled.load_shared(path)) is ctypes.PyDLL
    finally:
        mpc_compiled.keep_gil(before)


@pytest.mark.parametrize("variant", VARIANTS)
def test_trackers_of_the_same_settings_share_one_build_and_keep_their_own_warm_starts(variant):
    a, b = make(variant), make(variant)
    assert a._form is b._form and a._solver is b._solver and a._function is b._function
    assert make(variant, q_x=11.0)._form is not a._form  # other settings, another build
    ours, theirs = list(random_problems(5, 6)), list(random_problems(6, 6))
    interleaved = []
    for (state, x_ref, u_ref), (other, x_other, u_other) in zip(ours, theirs, strict=True):
        interleaved.append(a.track(state, x_ref=x_ref, u_ref=u_ref).u)
        b.track(other, x_ref=x_other, u_ref=u_other)
    a.reset()
    alone = [a.track(state, x_ref=x_ref, u_ref=u_ref).u for state, x_ref, u_ref in ours]
    np.testing.assert_array_equal(np.array(interleaved), np.array(alone))

"""Quintic candidates: boundary conditions, the longitudinal target, tracking references."""

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from controllers.config import Settings, TrajectoryConfig
from controllers.kinematics import RobotState
from controllers.trajectories import CandidateLibrary, longitudinal_target, tracking_reference
from tests.support.candidates import boundary, grid_candidates

LIB = CandidateLibrary(TrajectoryConfig(), 0.2)


def quintic(coeffs, t):
    return sum(c * t**i for i, c in enumerate(coeffs))


def test_grid_order_and_size():
    assert LIB.count == 9 and LIB.points == 25
    # candidate c = i_acc * 3 + i_target
    assert LIB.grid_acceleration.tolist() == [-0.05] * 3 + [0.0] * 3 + [0.05] * 3
    assert LIB.grid_target.tolist() == [1.0, 1.5, 2.0] * 3


def test_longitudinal_target_by_hand():
    # a = 0.05 from 0.5 m/s, cap 0.6: reaches the cap after 2 s, then cruises 3 s.
    d, v = longitudinal_target(0.5, [0.05], 5.0, 0.6)
    assert math.isclose(v[0], 0.6)
    assert math.isclose(d[0], 0.5 * 2 + 0.5 * 0.05 * 4 + 0.6 * 3)
    # a = -0.05 from 0.1 m/s: stops after 2 s, then stands.
    d, v = longitudinal_target(0.1, [-0.05], 5.0, 0.6)
    assert math.isclose(v[0], 0.0, abs_tol=1e-12) and math.isclose(d[0], 0.1 * 2 - 0.5 * 0.05 * 4)
    # a = 0: cruise.
    d, v = longitudinal_target(0.3, [0.0], 5.0, 0.6)
    assert math.isclose(d[0], 1.5) and math.isclose(v[0], 0.3)


def test_sample_matches_an_independent_quintic_solve():
    state = RobotState(1.0, 1.2, 0.2, 0.5, 0.3, 0.1)
    x, y = grid_candidates(LIB, state, v_max=0.6)
    T = 5.0
    for c in (0, 4, 8):
        bx, by = boundary(
            LIB, state, v_max=0.6, accelerations=LIB.grid_acceleration[[c]], targets=LIB.grid_target[[c]]
        )
        for samples, b in ((x, bx[:, 0]), (y, by[:, 0])):
            # independent: solve the 6x6 Vandermonde-like system with numpy.polyfit-free lstsq
            rows = [
                [1, 0, 0, 0, 0, 0],
                [0, 1, 0, 0, 0, 0],
                [0, 0, 2, 0, 0, 0],
                [T**i for i in range(6)],
                [i * T ** (i - 1) if i else 0 for i in range(6)],
                [i * (i - 1) * T ** (i - 2) if i > 1 else 0 for i in range(6)],
            ]
            coeffs = np.linalg.solve(np.array(rows, float), b)
            t = np.arange(25) * 0.2
            assert np.allclose(samples[0, :, c], quintic(coeffs, t), atol=1e-9)


@settings(max_examples=60, deadline=None)
@given(
    x=st.floats(-10, 10),
    y=st.floats(0.65, 2.35),
    theta=st.floats(-1.0, 1.0),
    v=st.floats(0, 0.61),
    w=st.floats(-1, 1),
    a=st.floats(-0.5, 0.5),
)
def test_boundary_conditions_hold_for_any_state(x, y, theta, v, w, a):
    state = RobotState(x, y, theta, v, w, a)
    lib = CandidateLibrary(TrajectoryConfig(), 0.2)
    xs, ys = grid_candidates(lib, state, v_max=0.6)
    vx, vy = state.velocity()
    ax, ay = state.acceleration()
    assert np.allclose(xs[:, 0, :].T, [x, vx, ax], atol=1e-9)
    assert np.allclose(ys[:, 0, :].T, [y, vy, ay], atol=1e-9)
    # terminal boundary values: the spec's targets, and a quintic through them ends there
    bx, by = boundary(lib, state, v_max=0.6, accelerations=lib.grid_acceleration, targets=lib.grid_target)
    T = 5.0
    for b in (bx, by):
        # polynomial through the boundary values evaluated at T returns pT, vT, aT
        rows = np.array(
            [
                [1, 0, 0, 0, 0, 0],
                [0, 1, 0, 0, 0, 0],
                [0, 0, 2, 0, 0, 0],
                [T**i for i in range(6)],
                [i * T ** (i - 1) if i else 0 for i in range(6)],
                [i * (i - 1) * T ** (i - 2) if i > 1 else 0 for i in range(6)],
            ],
            float,
        )
        coeffs = np.linalg.solve(rows, b)
        assert np.allclose(rows[3:] @ coeffs, b[3:], atol=1e-7)
    assert np.allclose(by[3], [1.0, 1.5, 2.0] * 3) and np.allclose(by[4:], 0)
    assert np.allclose(bx[5], 0) and np.all(bx[4] <= 0.6 + 1e-12) and np.all(bx[4] >= -1e-12)


def test_tracking_reference_on_a_straight_line():
    state = RobotState(0.0, 1.5, 0.0, 0.5)
    lib = CandidateLibrary(TrajectoryConfig(accelerations=(0.0,), lateral_targets=(1.5,)), 0.2)
    traj = lib.single(state, v_max=0.6, acceleration=0.0, target=1.5)
    x_ref, u_ref = tracking_reference(traj, offset=0, horizon=5)
    assert np.allclose(x_ref[:, 0], 0.5 * 0.2 * np.arange(1, 6))
    assert np.allclose(x_ref[:, 1:], [1.5, 0.0])
    assert np.allclose(u_ref, [0.5, 0.0])


def test_tracking_reference_turn_rate_on_a_circle_like_curve():
    # y' grows while x' is constant: w = x' y'' / (x'^2 + y'^2)
    state = RobotState(0.0, 1.0, 0.0, 0.5)
    traj = LIB.single(state, v_max=0.6, acceleration=0.0, target=2.0)
    _, u_ref = tracking_reference(traj, offset=3, horizon=1)
    vx, vy, ax, ay = traj.x[1, 3], traj.y[1, 3], traj.x[2, 3], traj.y[2, 3]
    assert math.isclose(u_ref[0, 1], (vx * ay - vy * ax) / (vx**2 + vy**2))
    assert math.isclose(u_ref[0, 0], math.hypot(vx, vy))


def test_reference_past_the_end_repeats_the_last_sample():
    traj = LIB.single(RobotState(0, 1.5, 0, 0.5), v_max=0.6, acceleration=0, target=1.5)
    x_ref, _ = tracking_reference(traj, offset=23, horizon=5)
    assert np.allclose(x_ref[1:, 0], traj.x[0, 24])


def test_settings_default_points():
    assert Settings().trajectory_points == 25 and Settings().decision_steps == 5

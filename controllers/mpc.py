"""Unicycle tracking MPC (paper Sec. IV-C), solved with CasADi's SQP method.

State X = (x [m], y [m], theta [rad]), input u = (v [m/s], w [rad/s]). Over N steps of dt [s]
(RK4 of x' = v cos th, y' = v sin th, th' = w) it minimises

    sum_{k<N} ||X(k+1) - x_ref[k]||_Q^2 + ||u(k) - u_ref[k]||_R^2

subject to 0 <= v <= v_max, |w| <= w_max and y_min <= y(k+1) <= y_max.

Formulation: single shooting over the 2N inputs; the N lateral positions are the constraints g.
The cost is a sum of squares, so the SQP uses its Gauss-Newton Hessian (always positive
definite, because R is) and CasADi's active-set QP ``qrqp``. Everything is built once; every
solve is warm-started from the previous plan and multipliers shifted by one step.

``MpcTracker`` runs the solver interpreted or as generated C (``controllers.mpc_compiled``);
``OptiTracker`` is the plain ``casadi.Opti`` + IPOPT baseline with the same API.

Convergence is checked by us, the same way for both paths (the generated solver reports
success even when it stops at ``max_iter``). With ``tol = MpcConfig.tolerance``, a solution is
accepted only when it is finite and, recomputed from the returned inputs and multipliers,

- primal: the largest bound or track violation <= tol [m, m/s, rad/s];
- stationarity: ||grad f + J_g' lam_g + lam_x||_inf <= tol (the cost is O(1..100), so an absolute
  tolerance is meaningful; these two are the SQP's own tol_pr / tol_du criteria);
- complementarity and multiplier signs: for every bound, min(|lam|, distance to the bound that
  the sign of lam points at) <= tol. This rejects a multiplier on an inactive bound, which the
  SQP's own test misses (it would make the stationarity residual vanish at any point).

The interpreted path must also report ``stats()['success']``. A failed solve never stops the
race: the tracker applies the previous successful plan shifted by one step while it lasts, then
a safe slow-down (``FALLBACK_DECEL``), and counts what happened in ``counters``.
"""

from __future__ import annotations

import logging
import math
import shutil
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np

from controllers import mpc_compiled  # now: it fixes the hash of the sources this process runs
from controllers.config import MpcConfig, RobotLimits, TrackConfig
from controllers.records import fast_init

log = logging.getLogger(__name__)

FALLBACK_DECEL = 0.5
"""Speed decrease of the safe slow-down [m/s^2]."""
QP_MAX_ITER = 50
"""Active-set iteration cap of one QP subproblem [-] (2N + N constraints; bounds a bad solve's time)."""

_METRICS = 3  # primal, stationarity, complementarity
NOT_FINITE = "not finite"
"""What ``_solve`` returns instead of a solution when the compiled path found a reference not finite."""


@fast_init
@dataclass(frozen=True)
class MpcResult:
    """One tracking step.

    ok: this solve converged (by the KKT check in the module docstring).
    u: (v [m/s], w [rad/s]) to apply now, from the solve or from a fallback.
    predicted: (N+1, 3) states (x [m], y [m], theta [rad]) from the current state under ``inputs``.
    inputs: (N, 2) plan (v [m/s], w [rad/s]) whose first row is ``u``.
    iterations: SQP iterations (0 for a fallback without a solve; -1 when unknown).
    solve_s: wall time of the solve [s].
    status: "ok", "fallback_shift" (shifted previous plan) or "fallback_stop" (safe slow-down).
    The arrays of a converged solve are read-only (the tracker keeps them as its fallback plan).
    """

    ok: bool
    u: tuple[float, float]
    predicted: np.ndarray
    inputs: np.ndarray
    iterations: int
    solve_s: float
    status: str


def unwrap_reference(theta: float, theta_ref: np.ndarray) -> np.ndarray:
    """Reference headings [rad] shifted by multiples of 2 pi: the first nearest ``theta``, each next
    nearest its predecessor, so a heading near +-pi never counts as a 2 pi error."""
    steps = np.diff(np.concatenate(([theta], np.asarray(theta_ref, dtype=float))))
    steps -= 2.0 * math.pi * np.floor((steps + math.pi) / (2.0 * math.pi))
    return theta + np.cumsum(steps)


def kkt_converged(metrics: np.ndarray | list[float], tolerance: float) -> bool:
    """The convergence check of the module docstring on (primal, stationarity, complementarity);
    False for non-finite values."""
    primal, stationarity, complementarity = (float(m) for m in metrics)
    return primal <= tolerance and stationarity <= tolerance and complementarity <= tolerance


class _Formulation:
    """The symbolic problem, shared by the solvers: parameters p = (X0 (3), x_ref (N x 3, row-major),
    u_ref (N x 2, row-major)); decision z = (v0, w0, v1, w1, ...)."""

    def __init__(self, limits: RobotLimits, track: TrackConfig, config: MpcConfig, dt: float):
        if config.horizon < 1:
            raise ValueError("MpcConfig.horizon must be >= 1")
        if dt <= 0:
            raise ValueError("dt must be > 0")
        self.n = n = config.horizon
        self.dt = dt
        self.n_p = 3 + 5 * n
        self.weights_q = np.array([config.q_x, config.q_y, config.q_theta], dtype=float)
        self.weights_r = np.array([config.r_v, config.r_w], dtype=float)
        if np.any(self.weights_q < 0) or np.any(self.weights_r <= 0):
            raise ValueError("MPC weights must be >= 0 (Q) and > 0 (R)")
        self.lbx = np.tile([0.0, -limits.w_max], n)
        self.ubx = np.tile([limits.v_max, limits.w_max], n)
        self.lbg = np.full(n, track.y_min)
        self.ubg = np.full(n, track.y_max)

        z = ca.SX.sym("z", 2 * n)
        p = ca.SX.sym("p", self.n_p)
        residuals, states = self.residuals(z, p)
        cost = ca.sumsqr(residuals)
        y = ca.vertcat(*[states[1, k + 1] for k in range(n)])
        self.nlp = {"x": z, "p": p, "f": cost, "g": y}
        # Gauss-Newton Hessian of the Lagrangian (the constraint curvature is left out).
        jac_r = ca.jacobian(residuals, z)
        lam_f, lam_g = ca.SX.sym("lam_f"), ca.SX.sym("lam_g", n)
        self.hess_lag = ca.Function(
            "nlp_hess_l",
            [z, p, lam_f, lam_g],
            [2.0 * lam_f * ca.mtimes(jac_r.T, jac_r)],
            ["x", "p", "lam_f", "lam_g"],
            ["hess_gamma_x_x"],
        )
        start = ca.SX.sym("x0", 3)
        _, rolled = self.residuals(z, ca.vertcat(start, ca.SX.zeros(self.n_p - 3)))
        self.rollout = ca.Function("mpc_rollout", [start, z], [rolled.T])
        # Convergence metrics for a candidate (z, lam_x, lam_g).
        lam_x, lam_y = ca.SX.sym("lam_x", 2 * n), ca.SX.sym("lam_y", n)
        stationarity = ca.gradient(cost, z) + ca.mtimes(ca.jacobian(y, z).T, lam_y) + lam_x
        values, lam = ca.vertcat(z, y), ca.vertcat(lam_x, lam_y)
        lower, upper = np.concatenate((self.lbx, self.lbg)), np.concatenate((self.ubx, self.ubg))
        primal = ca.mmax(ca.fmax(ca.fmax(values - upper, lower - values), 0.0))
        complementarity = ca.mmax(
            ca.fmax(
                ca.fmin(ca.fmax(lam, 0.0), ca.fabs(upper - values)),
                ca.fmin(ca.fmax(-lam, 0.0), ca.fabs(values - lower)),
            )
        )
        self.metrics = ca.Function(
            "mpc_metrics",
            [z, p, lam_x, lam_y],
            [ca.vertcat(primal, ca.norm_inf(stationarity), complementarity)],
        )
        # Heading unwrapping of the references, as a function of the raw parameters.
        theta_ref = p[3 + 2 : 3 + 3 * n : 3]
        previous, unwrapped = p[2], []
        for k in range(n):
            step = theta_ref[k] - previous
            step -= 2.0 * math.pi * ca.floor((step + math.pi) / (2.0 * math.pi))
            previous = previous + step
            unwrapped.append(previous)
        p_unwrapped = ca.SX(p)
        p_unwrapped[3 + 2 : 3 + 3 * n : 3] = ca.vertcat(*unwrapped)
        self.unwrap = ca.Function("mpc_unwrap", [p], [p_unwrapped])

    def step(self, state: Any, u: Any) -> Any:
        """(x, y, theta) after one RK4 step of dt [s] with constant u = (v, w) (SX or MX)."""
        dt = self.dt

        def f(s: Any) -> Any:
            return ca.vertcat(u[0] * ca.cos(s[2]), u[0] * ca.sin(s[2]), u[1])

        k1 = f(state)
        k2 = f(state + dt / 2 * k1)
        k3 = f(state + dt / 2 * k2)
        k4 = f(state + dt * k3)
        return state + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)

    def residuals(self, z: Any, p: Any) -> tuple[Any, Any]:
        """Weighted residual vector (cost = its squared norm) and the (3, N+1) predicted states."""
        n = self.n
        sq_q, sq_r = np.sqrt(self.weights_q), np.sqrt(self.weights_r)
        state, states, res = p[:3], [p[:3]], []
        for k in range(n):
            u = z[2 * k : 2 * k + 2]
            state = self.step(state, u)
            states.append(state)
            x_ref = p[3 + 3 * k : 6 + 3 * k]
            u_ref = p[3 + 3 * n + 2 * k : 5 + 3 * n + 2 * k]
            res += [sq_q[i] * (state[i] - x_ref[i]) for i in range(3)]
            res += [sq_r[i] * (u[i] - u_ref[i]) for i in range(2)]
        return ca.vertcat(*res), ca.horzcat(*states)

    def solver(self, config: MpcConfig) -> ca.Function:
        """The SQP solver (all printing off, failures reported, not raised)."""
        quiet_qp = {
            "print_iter": False,
            "print_header": False,
            "print_info": False,
            "error_on_fail": False,
            "print_time": False,
            "max_iter": QP_MAX_ITER,
        }
        options = {
            "qpsol": "qrqp",
            "qpsol_options": quiet_qp,
            "hess_lag": self.hess_lag,
            "max_iter": config.max_iter,
            "tol_pr": config.tolerance,
            "tol_du": config.tolerance,
            "calc_lam_p": False,
            "print_header": False,
            "print_iteration": False,
            "print_status": False,
            "print_time": False,
            "error_on_fail": False,
        }
        return ca.nlpsol("mpc_sqp", "sqpmethod", self.nlp, options)

    @property
    def n_in(self) -> int:
        """Length of the step function's input: p (3 + 5N), guess (5N), shift flag (1)."""
        return self.n_p + 5 * self.n + 1

    @property
    def n_out(self) -> int:
        """Length of its output: z (2N), lam_x (2N), lam_g (N), states (3(N+1)), metrics (3)."""
        return 5 * self.n + 3 * (self.n + 1) + _METRICS

    def step_function(self, solver: ca.Function) -> ca.Function:
        """One vector in, one vector out: unwrap the headings, shift the guess (when the flag is 1),
        solve, roll out the plan, compute the convergence metrics."""
        n, n_p = self.n, self.n_p
        inp = ca.MX.sym("in", self.n_in)
        p = self.unwrap(inp[:n_p])
        guess = inp[n_p : n_p + 5 * n]
        z0, lam_x0, lam_g0 = guess[: 2 * n], guess[2 * n : 4 * n], guess[4 * n :]
        shift = inp[n_p + 5 * n]

        def shifted(v: Any, width: int) -> Any:
            return ca.if_else(shift, ca.vertcat(v[width:], v[-width:]), v)

        sol = solver(
            x0=shifted(z0, 2),
            p=p,
            lbx=self.lbx,
            ubx=self.ubx,
            lbg=self.lbg,
            ubg=self.ubg,
            lam_x0=shifted(lam_x0, 2),
            lam_g0=shifted(lam_g0, 1),
        )
        z = ca.fmin(ca.fmax(sol["x"], self.lbx), self.ubx)
        states = self.rollout(p[:3], z)
        metrics = self.metrics(sol["x"], p, sol["lam_x"], sol["lam_g"])
        out = ca.vertcat(z, sol["lam_x"], sol["lam_g"], ca.vec(states.T), metrics)
        return ca.Function("racelab_mpc_step", [inp], [out])


_BUILDS: dict[tuple, Any] = {}
_BUILDS_LOCK = threading.Lock()


def _shared(kind: str, key: tuple, build: Callable[[], Any]) -> Any:
    """The process's one ``build()`` of ``kind`` for ``key``: the symbolic problem and its solver
    are immutable once built, so every tracker of the same settings shares them (a server starting
    20 sessions at once built 20 copies, ~90 % of a session's set-up time). Built under a lock, so
    simultaneous first uses build it once."""
    with _BUILDS_LOCK:
        if (kind, key) not in _BUILDS:
            _BUILDS[kind, key] = build()
        return _BUILDS[kind, key]


class _TrackerBase:
    """Fallback handling, counters and the shared ``track`` logic; subclasses provide ``_solve``."""

    compiled: bool = False
    _references_checked_in_c: bool = False

    def __init__(self, *, limits: RobotLimits, track: TrackConfig, config: MpcConfig, dt: float):
        self.limits, self.track_config, self.config, self.dt = limits, track, config, dt
        self._build_key = (limits, track, config, float(dt))
        self._form = _shared("formulation", self._build_key, lambda: _Formulation(limits, track, config, dt))
        self.horizon = self._form.n
        self.counters: dict[str, int] = {"solves": 0, "failures": 0, "fallback_shift": 0, "fallback_stop": 0}
        self._plan: np.ndarray | None = None  # last successful plan (N, 2)
        self._plan_next = 0  # its first unused row
        self._last_v = 0.0
        self._x_shape, self._u_shape = (self.horizon, 3), (self.horizon, 2)

    def reset(self) -> None:
        """Forget the warm start, the previous plan and the remembered speed (a new trial)."""
        self._plan, self._plan_next, self._last_v = None, 0, 0.0
        self._reset_guess()

    def track(self, state: Any, *, x_ref: Any, u_ref: Any) -> MpcResult:
        """Inputs that track the references from ``state``.

        state: (x [m], y [m], theta [rad]); a longer array (e.g. ``RobotState.as_list()``) also gives
        the current speed v [m/s] as its 4th element, used by the safe slow-down.
        x_ref: (N, 3) reference states for steps 1..N; theta_ref may be wrapped (e.g. from atan2).
        u_ref: (N, 2) reference inputs (v [m/s], w [rad/s]) for steps 0..N-1.
        """
        state = np.asarray(state, dtype=float).ravel()
        x_ref = np.asarray(x_ref, dtype=float)
        u_ref = np.asarray(u_ref, dtype=float)
        if state.shape[0] < 3 or x_ref.shape != self._x_shape or u_ref.shape != self._u_shape:
            n = self.horizon
            raise ValueError(
                f"need state (3,), x_ref ({n}, 3), u_ref ({n}, 2); got {state.shape}, "
                f"{x_ref.shape}, {u_ref.shape}"
            )
        pose = state[:4].tolist()
        if not (math.isfinite(pose[0]) and math.isfinite(pose[1]) and math.isfinite(pose[2])):
            raise ValueError(f"state must be finite, got {state[:3]}")
        if len(pose) > 3 and math.isfinite(pose[3]):
            self._last_v = pose[3]
        counters = self.counters
        counters["solves"] += 1
        start = time.perf_counter()
        # Generated code can report a NaN problem as solved; neither path may try. The compiled
        # path checks the references in C, in the same call as the solve (``_solve`` says so).
        if not self._references_checked_in_c and not (np.isfinite(x_ref).all() and np.isfinite(u_ref).all()):
            return self._not_finite(state, start)
        try:
            solved = self._solve(state, x_ref, u_ref)
        except Exception:  # a failed solve must never stop the race
            log.debug("MPC solve raised", exc_info=True)
            solved = None
        if solved is NOT_FINITE:
            return self._not_finite(state, start)
        solve_s = time.perf_counter() - start
        if solved is not None and solved[0]:
            _, inputs, predicted, iterations = solved
            self._plan, self._plan_next = inputs, 1
            v, w = inputs[0].tolist()
            self._last_v = v
            return MpcResult(True, (v, w), predicted, inputs, iterations, solve_s, "ok")
        counters["failures"] += 1
        iterations = solved[3] if solved is not None else 0
        return self._fallback(state[:3], iterations, solve_s)

    def _not_finite(self, state: np.ndarray, start: float) -> MpcResult:
        log.debug("MPC reference is not finite: falling back")
        self.counters["failures"] += 1
        return self._fallback(state[:3], 0, time.perf_counter() - start)

    def _fallback(self, state: np.ndarray, iterations: int, solve_s: float) -> MpcResult:
        n = self.horizon
        if self._plan is not None and self._plan_next < n:
            inputs = self._plan[self._plan_next :]
            inputs = np.vstack([inputs, np.repeat(inputs[-1:], n - len(inputs), axis=0)])
            self._plan_next += 1
            status = "fallback_shift"
            self._guess_from_plan(inputs)
        else:
            self._plan = None
            speeds = np.maximum(0.0, self._last_v - FALLBACK_DECEL * self.dt * np.arange(1, n + 1))
            inputs = np.column_stack([np.minimum(speeds, self.limits.v_max), np.zeros(n)])
            status = "fallback_stop"
            self._reset_guess()
        self.counters[status] += 1
        predicted = np.array(self._form.rollout(state, inputs.ravel()))
        v, w = float(inputs[0, 0]), float(inputs[0, 1])
        self._last_v = v
        return MpcResult(False, (v, w), predicted, inputs, iterations, solve_s, status)

    # Subclass hooks.
    def _solve(
        self, state: np.ndarray, x_ref: np.ndarray, u_ref: np.ndarray
    ) -> tuple[bool, np.ndarray, np.ndarray, int]:
        """(converged, inputs (N, 2), predicted (N+1, 3), iterations), or ``NOT_FINITE``."""
        raise NotImplementedError

    def _reset_guess(self) -> None:
        """Next solve starts cold (from u_ref clipped to the limits)."""

    def _guess_from_plan(self, inputs: np.ndarray) -> None:
        """Next solve starts from ``inputs`` shifted by one step (no multipliers)."""


def _solver_and_step(form: _Formulation, config: MpcConfig) -> tuple[ca.Function, ca.Function]:
    solver = form.solver(config)
    return solver, form.step_function(solver)


class MpcTracker(_TrackerBase):
    """The tracking MPC: CasADi SQP (Gauss-Newton Hessian, qrqp), interpreted or generated C.

    limits: the robot's speed and turn-rate limits; track: lateral bounds of its centre;
    config: horizon, weights, iteration cap, tolerance and ``compiled`` ("auto", "yes", "no");
    dt: sample time [s]. ``compiled`` is True when the generated-C solver is in use.
    """

    def __init__(self, *, limits: RobotLimits, track: TrackConfig, config: MpcConfig, dt: float):
        super().__init__(limits=limits, track=track, config=config, dt=dt)
        form = self._form
        if config.compiled not in ("auto", "yes", "no"):
            raise ValueError(f"MpcConfig.compiled must be 'auto', 'yes' or 'no', got {config.compiled!r}")
        self._solver, self._function = _shared(
            "solver", self._build_key, lambda: _solver_and_step(form, config)
        )
        self._native = None
        if config.compiled == "yes" or (config.compiled == "auto" and shutil.which("gcc")):
            try:
                self._native = mpc_compiled.load(
                    self._function, self._cache_key(), n_in=form.n_in, n_out=form.n_out
                )
            except Exception as exc:
                if config.compiled == "yes":
                    raise RuntimeError(
                        f"MpcConfig.compiled='yes' but the C solver is unavailable: {exc}"
                    ) from exc
                log.warning("MPC code generation failed (%s); using the interpreted solver", exc)
        self.compiled = self._native is not None
        self._inp = self._native.inp if self._native is not None else np.zeros(form.n_in)
        self._n_p = form.n_p
        n = form.n
        self._lb_u, self._ub_u = form.lbx[:2], form.ubx[:2]
        self._slices = (slice(3, 3 + 3 * n), slice(3 + 3 * n, 3 + 5 * n))
        self._guess = slice(form.n_p, form.n_p + 5 * n)
        self._shift = form.n_p + 5 * n
        self._warm = False
        self._last_out = np.full(form.n_out, np.nan)
        # Views of the input vector, filled in place at every solve.
        inp = self._inp
        self._in_state = inp[:3]
        self._in_x_ref = inp[self._slices[0]].reshape(n, 3)
        self._in_u_ref = inp[self._slices[1]].reshape(n, 2)
        self._in_guess = inp[self._guess]
        self._kept = 5 * n + 3 * (n + 1)  # z, lam_x, lam_g, states: what a result keeps
        self._tolerance = float(config.tolerance)
        if self._native is not None:
            self._native.configure_check(
                tolerance=self._tolerance, guess_offset=form.n_p, n_guess=5 * n, n_check=form.n_p
            )
            self._references_checked_in_c = True

    def _cache_key(self) -> dict[str, Any]:
        form, c = self._form, self.config
        return {
            "casadi": ca.__version__,
            "horizon": form.n,
            "q": form.weights_q.tolist(),
            "r": form.weights_r.tolist(),
            "v_max": self.limits.v_max,
            "w_max": self.limits.w_max,
            "y_min": self.track_config.y_min,
            "y_max": self.track_config.y_max,
            "dt": self.dt,
            "max_iter": c.max_iter,
            "tolerance": c.tolerance,
            "qp_max_iter": QP_MAX_ITER,
        }

    def _reset_guess(self) -> None:
        self._warm = False

    def _guess_from_plan(self, inputs: np.ndarray) -> None:
        n = self.horizon
        guess = self._inp[self._guess]
        guess[: 2 * n] = inputs.ravel()
        guess[2 * n :] = 0.0
        self._warm = True

    def _solve(
        self, state: np.ndarray, x_ref: np.ndarray, u_ref: np.ndarray
    ) -> tuple[bool, np.ndarray, np.ndarray, int]:
        n, inp = self.horizon, self._inp
        self._in_state[:] = state[:3]
        self._in_x_ref[:] = x_ref
        self._in_u_ref[:] = u_ref
        if self._warm:
            inp[self._shift] = 1.0
        else:  # cold start from the reference inputs
            guess = self._in_guess
            guess[: 2 * n] = np.clip(u_ref, self._lb_u, self._ub_u).ravel()
            guess[2 * n :] = 0.0
            inp[self._shift] = 0.0
        native = self._native
        if native is not None:  # the same checks and warm-start copy, in C
            out = native.out
            ok, iterations = native.checked_call()
            if ok is None:
                return NOT_FINITE
        else:
            out = self._last_out = np.asarray(self._function(inp)).ravel()
            stats = self._function.stats()
            iterations, success = int(stats["iter_count"]), bool(stats["success"])
            ok = success and bool(np.isfinite(out).all()) and kkt_converged(out[-_METRICS:], self._tolerance)
            if ok:
                self._in_guess[:] = out[: 5 * n]
        if ok:
            self._warm = True
        # One read-only snapshot: the inputs are kept as the fallback plan, the states are returned.
        kept = out[: self._kept].copy()
        kept.setflags(write=False)
        inputs = kept[: 2 * n].reshape(n, 2)
        predicted = kept[5 * n :].reshape(n + 1, 3)
        return ok, inputs, predicted, iterations

    def last_metrics(self) -> dict[str, float]:
        """Convergence metrics of the last solve: primal [m, m/s, rad/s], stationarity and
        complementarity [-] (see the module docstring)."""
        out = self._native.out if self._native is not None else self._last_out
        names = ("primal", "stationarity", "complementarity")
        return dict(zip(names, (float(v) for v in out[-_METRICS:]), strict=True))


class OptiTracker(_TrackerBase):
    """Baseline "most users would build": ``casadi.Opti`` + IPOPT on the same problem, warm-started
    with the shifted previous plan; converged means IPOPT reports success and the result is finite.
    Same API as ``MpcTracker`` (``compiled`` is always False)."""

    def __init__(self, *, limits: RobotLimits, track: TrackConfig, config: MpcConfig, dt: float):
        super().__init__(limits=limits, track=track, config=config, dt=dt)
        form, n = self._form, self._form.n
        opti = ca.Opti()
        u = opti.variable(2 * n)
        p = opti.parameter(form.n_p)
        residuals, states = form.residuals(u, p)
        opti.minimize(ca.sumsqr(residuals))
        opti.subject_to(opti.bounded(form.lbx, u, form.ubx))
        opti.subject_to(opti.bounded(form.lbg, states[1, 1:].T, form.ubg))
        opti.solver("ipopt", {"print_time": False}, {"print_level": 0, "sb": "yes", "tol": config.tolerance})
        self._opti, self._u, self._p = opti, u, p
        self._next_guess: np.ndarray | None = None

    def _reset_guess(self) -> None:
        self._next_guess = None

    def _guess_from_plan(self, inputs: np.ndarray) -> None:
        self._next_guess = np.vstack([inputs[1:], inputs[-1:]]).ravel()

    def _solve(
        self, state: np.ndarray, x_ref: np.ndarray, u_ref: np.ndarray
    ) -> tuple[bool, np.ndarray, np.ndarray, int]:
        n, form = self.horizon, self._form
        x_ref = x_ref.copy()
        x_ref[:, 2] = unwrap_reference(state[2], x_ref[:, 2])
        p = np.concatenate((state[:3], x_ref.ravel(), u_ref.ravel()))
        guess = self._next_guess
        if guess is None:
            guess = np.clip(u_ref, form.lbx[:2], form.ubx[:2]).ravel()
        self._opti.set_value(self._p, p)
        self._opti.set_initial(self._u, guess)
        sol = self._opti.solve_limited()
        stats = self._opti.stats()
        z = np.clip(np.asarray(sol.value(self._u), dtype=float).ravel(), form.lbx, form.ubx)
        ok = bool(stats["success"]) and bool(np.isfinite(z).all())
        inputs = z.reshape(n, 2)
        inputs.flags.writeable = False  # kept as the fallback plan
        predicted = np.array(form.rollout(state[:3], z))
        if ok:
            self._next_guess = np.concatenate((z[2:], z[-2:]))
        return ok, inputs, predicted, int(stats.get("iter_count", -1))

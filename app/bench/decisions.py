"""``racelab bench``: decision, MPC and whole-trial timings, measured side by side in one run.

The baseline is the tracker most users would build: the same MPC written with ``casadi.Opti``
and solved by IPOPT, in the same race loop.
"""

from __future__ import annotations

import platform
import statistics
import time

import casadi
import numpy as np

from app.race.players import Workshop, parse_opponent
from app.race.trial import Trial
from controllers.config import Settings
from controllers.ego import EgoController
from controllers.kinematics import RobotState
from controllers.levelk import play, play_numpy
from controllers.mpc import OptiTracker
from controllers.players import Observation
from controllers.trajectories import tracking_reference

PAPER_DECISION_MS = 3.82
"""The paper's mean decision time (MATLAB R2021a, Intel i5-9500) [ms]."""
TRIAL_SEED = 1
TRIAL_OPPONENT = "level1"


def _summary(seconds: list[float], scale: float = 1e6) -> dict[str, float]:
    values = np.asarray(seconds) * scale
    return {
        "median": float(np.median(values)),
        "p99": float(np.percentile(values, 99)),
        "mean": float(values.mean()),
        "n": len(values),
    }


def random_states(settings: Settings, n: int, seed: int = 0) -> list[tuple[RobotState, RobotState]]:
    """n random (ego, opponent) pairs on the track, the opponent up to 2 m behind."""
    rng = np.random.default_rng(seed)
    t = settings.track
    pairs = []
    for _ in range(n):
        ego = RobotState(
            rng.uniform(0, 20),
            rng.uniform(t.y_min, t.y_max),
            rng.uniform(-0.6, 0.6),
            rng.uniform(0, settings.ego.v_max),
            rng.uniform(-1, 1),
            rng.uniform(-0.5, 0.5),
        )
        pairs.append((ego, _random_chaser(rng, settings, ego)))
    return pairs


def _random_chaser(rng: np.random.Generator, settings: Settings, ego: RobotState) -> RobotState:
    """A random opponent 0.3-2 m behind ``ego``, anywhere across the track."""
    t = settings.track
    return RobotState(
        ego.x - rng.uniform(0.3, 2.0),
        rng.uniform(t.y_min, t.y_max),
        rng.uniform(-0.6, 0.6),
        rng.uniform(0, settings.opponent.v_max),
        rng.uniform(-1, 1),
        rng.uniform(-0.5, 0.5),
    )


def time_decisions(workshop: Workshop, pairs) -> dict[str, dict[str, float]]:
    """The level-K game (both robots, all levels) and the ego's whole decision, per state [us].

    ``decision_us`` is the game as the model plays it (in C when the model is compiled);
    ``decision_numpy_us`` the numpy path on the same states, timed alternately with it.
    """
    model = workshop.model
    game_s, numpy_s, decision_s = [], [], []
    ego = EgoController(workshop.settings, mixing=True, tracker=workshop.tracker("ego"), model=model)
    path = np.zeros((11, 2))
    for i, (e, o) in enumerate(pairs):
        views = ((e, o), (o, e)) if i % 2 == 0 else ((e, o),)  # even: also the opponent's side
        runs = ((play, game_s), (play_numpy, numpy_s))
        for runner, times in runs if i % 4 < 2 else runs[::-1]:
            for a, b in views:
                started = time.perf_counter()
                runner(model, ego=a, opponent=b)
                times.append(time.perf_counter() - started)
        path[:] = (o.x, o.y)
        ego.reset(0)
        ego.decide(Observation(0, 0.0, e, o, path[:1]))  # a first decision, so the timed one updates P
        model.forget()  # the timed decision plays its game from scratch
        decision = ego.decide(Observation(5, 1.0, e, o, path[:6]))
        decision_s.append(decision.decision_s)
    return {
        "decision_us": {**_summary(game_s), "compiled": model.compiled},
        "decision_numpy_us": _summary(numpy_s),
        "ego_decision_us": _summary(decision_s),
    }


def tracking_problems(settings: Settings, n: int) -> list[tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """n realistic tracking problems (state, x_ref, u_ref) recorded from closed-loop trials."""
    workshop = Workshop(settings)
    problems: list = []
    seed = 0
    while len(problems) < n:
        ego = workshop.ego("mixed")
        trial = Trial(settings, ego=ego, opponent=workshop.opponent(parse_opponent("random")), seed=seed)
        while not trial.finished and len(problems) < n:
            before = trial.ego
            trial.step()
            offset = (trial.step_index - 1) - ego._decision_step
            x_ref, u_ref = tracking_reference(ego._reference, offset=offset, horizon=settings.mpc.horizon)
            problems.append((np.array([before.x, before.y, before.theta]), x_ref, u_ref))
        seed += 1
    return problems


def time_tracker(tracker, problems) -> tuple[dict[str, float], int]:
    """Solve times of a warm-started tracker over the problems in order [us], and its failures."""
    tracker.reset()
    times = []
    for state, x_ref, u_ref in problems:
        result = tracker.track(state, x_ref=x_ref, u_ref=u_ref)
        times.append(result.solve_s)
    return _summary(times), tracker.counters["failures"]


def time_trials(workshop: Workshop, n: int) -> dict[str, float]:
    """Wall time of n 60 s trials (mixed vs level-1, a seed that runs the full minute) [s]."""
    walls, outcomes = [], set()
    for _ in range(n):
        trial = Trial(
            workshop.settings,
            ego=workshop.ego("mixed"),
            opponent=workshop.opponent(parse_opponent(TRIAL_OPPONENT)),
            seed=TRIAL_SEED,
        )
        started = time.perf_counter()
        result = trial.run()
        walls.append(time.perf_counter() - started)
        outcomes.add((result.outcome, result.steps))
    return {"median": statistics.median(walls), "min": min(walls), "n": n, "outcomes": sorted(outcomes)}


def run_bench(
    *, samples: int = 2000, trials: int = 5, quick: bool = False, settings: Settings | None = None
) -> dict:
    """Every timing of the benchmark table in app/bench/README.md, in one run on this machine.

    settings: what to measure (default: the paper's), e.g. a 5 x 5 or 7 x 7 candidate library.
    """
    if quick:
        samples, trials = min(samples, 200), min(trials, 1)
    settings = settings if settings is not None else Settings()
    compiled_settings = settings.with_overrides(["mpc.compiled=auto"])
    interpreted_settings = settings.with_overrides(["mpc.compiled=no"])
    ours = Workshop(compiled_settings)
    interpreted = Workshop(interpreted_settings)
    baseline = Workshop(interpreted_settings, tracker_factory=OptiTracker)
    decisions = time_decisions(ours, random_states(settings, samples))
    problems = tracking_problems(settings, samples)
    compiled_tracker = ours.tracker("ego")
    mpc, mpc_failures = time_tracker(compiled_tracker, problems)
    mpc_interp, interp_failures = time_tracker(interpreted.tracker("ego"), problems)
    opti_problems = problems[: max(50, samples // 10)]
    mpc_opti, opti_failures = time_tracker(baseline.tracker("ego"), opti_problems)
    trial_ours = time_trials(ours, trials)
    trial_interp = time_trials(interpreted, trials)
    trial_opti = time_trials(baseline, max(1, trials // 2))
    return {
        "machine": {
            "python": platform.python_version(),
            "processor": platform.processor() or platform.machine(),
            "casadi": casadi.__version__,
            "numpy": np.__version__,
        },
        **decisions,
        "mpc_us": {
            **mpc,
            "compiled": bool(getattr(compiled_tracker, "compiled", False)),
            "failures": mpc_failures,
        },
        "mpc_interpreted_us": {**mpc_interp, "failures": interp_failures},
        "trial_s": trial_ours,
        "trial_interpreted_s": trial_interp,
        "baseline": {"mpc_us": {**mpc_opti, "failures": opti_failures}, "trial_s": trial_opti},
        "speedup_trial": trial_opti["median"] / trial_ours["median"],
        "speedup_mpc": mpc_opti["median"] / mpc["median"],
        "paper_decision_ms": PAPER_DECISION_MS,
        "candidates": len(settings.trajectory.accelerations) * len(settings.trajectory.lateral_targets),
    }


def format_bench(report: dict) -> str:
    """The report as a table."""
    d, dn, e, m, mi = (
        report["decision_us"],
        report["decision_numpy_us"],
        report["ego_decision_us"],
        report["mpc_us"],
        report["mpc_interpreted_us"],
    )
    b = report["baseline"]
    game = "C game" if d["compiled"] else "numpy game, no gcc"
    lines = [
        f"{'measure':<50} {'median':>10} {'p99':>10}",
        f"{f'level-K decision, both robots, all levels ({game})':<50} {d['median']:>7.1f} us {d['p99']:>7.1f} us",
        f"{'level-K decision, numpy path':<50} {dn['median']:>7.1f} us {dn['p99']:>7.1f} us",
        f"{'ego decision (game + belief + mixing)':<50} {e['median']:>7.1f} us {e['p99']:>7.1f} us",
        f"{'MPC solve, ' + ('compiled' if m['compiled'] else 'interpreted (no gcc)'):<50} "
        f"{m['median']:>7.1f} us {m['p99']:>7.1f} us",
        f"{'MPC solve, interpreted':<50} {mi['median']:>7.1f} us {mi['p99']:>7.1f} us",
        f"{'MPC solve, baseline Opti + ipopt':<50} {b['mpc_us']['median']:>7.1f} us {b['mpc_us']['p99']:>7.1f} us",
        f"{'60 s trial, ours':<50} {report['trial_s']['median']:>8.3f} s",
        f"{'60 s trial, interpreted MPC':<50} {report['trial_interpreted_s']['median']:>8.3f} s",
        f"{'60 s trial, baseline Opti + ipopt':<50} {b['trial_s']['median']:>8.3f} s",
        f"speedup per trial vs baseline: {report['speedup_trial']:.1f} x; per MPC solve: {report['speedup_mpc']:.1f} x",
        f"MPC failures: compiled {m['failures']}, interpreted {mi['failures']}, baseline {b['mpc_us']['failures']}",
        f"paper's decision time: {report['paper_decision_ms']} ms (MATLAB) vs ours {d['median'] / 1000:.3f} ms",
        f"decision, C game vs numpy path: {dn['median'] / d['median']:.1f} x faster (median)",
    ]
    return "\n".join(lines)


def time_libraries(samples: int = 300, rounds: int = 3) -> dict[str, dict[str, float]]:
    """Per candidate library (``CANDIDATE_LIBRARIES``), side by side in alternating rounds on the same
    random states: the level-K game and the mixed and safe controllers' whole decision, medians [us]."""
    from controllers.config import CANDIDATE_LIBRARIES

    shops = {
        name: Workshop(Settings().with_overrides([f"trajectory.library={name}"]))
        for name in CANDIDATE_LIBRARIES
    }
    states = random_states(Settings(), samples)
    times: dict[str, dict[str, list[float]]] = {n: {"game": [], "mixed": [], "safe": []} for n in shops}
    path = np.zeros((11, 2))
    for _ in range(rounds):
        for name, workshop in shops.items():
            model = workshop.model
            egos = {
                kind: EgoController(
                    workshop.settings,
                    mixing=True,
                    safety=kind == "safe",
                    tracker=workshop.tracker("ego"),
                    model=model,
                )
                for kind in ("mixed", "safe")
            }
            for e, o in states:
                started = time.perf_counter()
                play(model, ego=e, opponent=o)
                times[name]["game"].append(time.perf_counter() - started)
                path[:] = (o.x, o.y)
                for kind, ego in egos.items():
                    ego.reset(0)
                    ego.decide(Observation(0, 0.0, e, o, path[:1]))
                    model.forget()
                    times[name][kind].append(ego.decide(Observation(5, 1.0, e, o, path[:6])).decision_s)
    return {
        name: {
            "candidates": float(workshop.model.library.count),
            **{f"{kind}_us": statistics.median(values) * 1e6 for kind, values in times[name].items()},
        }
        for name, workshop in shops.items()
    }


def format_libraries(report: dict[str, dict[str, float]]) -> str:
    """The candidate libraries' decision costs as a table."""
    lines = [f"{'library':<8} {'cands':>5} {'game us':>9} {'mixed decision us':>18} {'safe decision us':>17}"]
    for name, r in report.items():
        lines.append(
            f"{name:<8} {int(r['candidates']):>5} {r['game_us']:>9.1f} {r['mixed_us']:>18.1f} {r['safe_us']:>17.1f}"
        )
    return "\n".join(lines)


def random_chasers(settings: Settings, pairs, extra: int, seed: int = 1) -> list[tuple[RobotState, ...]]:
    """For each (ego, opponent) of ``random_states``, ``extra`` more chasers drawn alike (up to 2 m
    behind the ego, anywhere across the track): the states of races against 1 + extra chasers."""
    rng = np.random.default_rng(seed)
    out = []
    for ego, opponent in pairs:
        more = tuple(_random_chaser(rng, settings, ego) for _ in range(extra))
        out.append((opponent, *more))
    return out


def time_opponent_counts(
    most: int, *, samples: int = 300, rounds: int = 3, settings: Settings | None = None
) -> dict[str, dict[str, dict[str, float]]]:
    """The ego's whole decision against 1..``most`` chasers on the same random states, the counts
    alternating within each round, for the mixed and the safe controller: median and p99 [us] per
    (controller, count). Each decision follows a first one (so the belief updates) and plays its
    games from scratch."""
    settings = settings if settings is not None else Settings()
    workshop = Workshop(settings)
    model = workshop.model
    pairs = random_states(settings, samples)
    races = random_chasers(settings, pairs, most - 1)
    counts = range(1, most + 1)
    kinds = ("mixed", "safe")
    times: dict[str, dict[int, list[float]]] = {kind: {n: [] for n in counts} for kind in kinds}
    egos = {
        kind: EgoController(
            settings, mixing=True, safety=kind == "safe", tracker=workshop.tracker("ego"), model=model
        )
        for kind in kinds
    }
    paths = [np.zeros((6, 2)) for _ in range(most)]
    for r in range(rounds):
        for i, ((e, _), chasers) in enumerate(zip(pairs, races, strict=True)):
            order = list(counts) if (i + r) % 2 == 0 else list(counts)[::-1]
            for n in order:
                own = chasers[:n]
                for path, chaser in zip(paths, own, strict=False):
                    path[:] = (chaser.x, chaser.y)
                first = [p[:1] for p in paths[:n]]
                later = [p[:6] for p in paths[:n]]
                for kind, ego in egos.items():
                    ego.reset(0)
                    ego.decide(Observation(0, 0.0, e, own[0], first[0], own[1:], tuple(first[1:])))
                    model.forget()
                    decision = ego.decide(Observation(5, 1.0, e, own[0], later[0], own[1:], tuple(later[1:])))
                    times[kind][n].append(decision.decision_s)
    return {
        kind: {str(n): _summary(values) for n, values in by_count.items()} for kind, by_count in times.items()
    }


def format_opponent_counts(report: dict[str, dict[str, dict[str, float]]]) -> str:
    """The decision time per chaser count as a table."""
    lines = [f"{'controller':<11} {'chasers':>7} {'median':>10} {'p99':>10} {'x one chaser':>13}"]
    for kind, by_count in report.items():
        one = by_count["1"]["median"]
        for n, r in by_count.items():
            lines.append(
                f"{kind:<11} {n:>7} {r['median']:>7.1f} us {r['p99']:>7.1f} us {r['median'] / one:>12.2f}x"
            )
    return "\n".join(lines)

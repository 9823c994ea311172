"""The ego robot's controller: level-K decisions, level estimation, mixing, MPC tracking (Sec. IV).

Every ``decision.period_s`` the controller plays the level-K game from the current state,
updates its belief about the opponent's level from how the opponent really moved since the
previous decision, and mixes the best response to the estimated level with the fail-safe
response to the least likely one. Between decisions it tracks that reference with the MPC.
``mixing=False`` is the paper's conventional level-K baseline (P_c held at 0).
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from controllers.belief import (
    best_matches,
    estimated_level,
    initial_belief,
    least_likely_level,
    match_distances,
    update_belief,
)
from controllers.config import Settings
from controllers.levelk import Game, GameModel
from controllers.mixing import mix, update_potential
from controllers.players import Action, Observation
from controllers.records import fast_init
from controllers.trajectories import CandidateLibrary, Trajectory, tracking_reference

if TYPE_CHECKING:
    from controllers.mpc import MpcTracker


@fast_init
@dataclass(frozen=True)
class EgoDecision:
    """Everything the ego decided at one decision step (one trace line).

    belief: P(k) for opponent levels 0..2 after this decision's update [-];
    distances: each level's match distance [m] (None at the first decision);
    matched: levels that got the +delta_p (None at the first decision);
    estimated_level: k* = argmax P; fail_level: k_fail; potential: P_c [-];
    best_level, fail_safe_level: the ego levels used (k* + 1, k_fail + 1);
    best, fail_safe, mixed: the ego's reference trajectories; game: candidates and choices;
    decision_s: wall time of the decision [s].
    """

    step: int
    time_s: float
    belief: np.ndarray
    distances: np.ndarray | None
    matched: np.ndarray | None
    estimated_level: int
    fail_level: int
    potential: float
    best_level: int
    fail_safe_level: int
    best: Trajectory
    fail_safe: Trajectory
    mixed: Trajectory
    game: Game
    decision_s: float


class EgoController:
    """The leading robot's mind; ``mixing`` selects the paper's controller or its baseline."""

    def __init__(
        self, settings: Settings, *, mixing: bool, tracker: MpcTracker, model: GameModel | None = None
    ):
        self.settings = settings
        self.mixing = mixing
        self.kind = "mixed" if mixing else "conventional"
        self.tracker = tracker
        self.model = model or GameModel(CandidateLibrary(settings.trajectory, settings.trial.dt), settings)
        self._decision_steps = settings.decision_steps
        self._horizon = settings.mpc.horizon
        self.reset(0)

    def reset(self, seed: int) -> None:
        """Start a trial: even belief, P_c = 0, no predictions, a cold tracker."""
        del seed  # the ego is deterministic
        self.belief = initial_belief()
        self.potential = 0.0
        self._predictions: np.ndarray | None = None
        self._decision_step = 0
        self._reference: Trajectory | None = None
        self.tracker.reset()

    def decide(self, observation: Observation) -> EgoDecision:
        """Play the game at this step and set the reference to track until the next decision."""
        started = time.perf_counter()
        settings = self.settings
        game = self.model.play(observation.own, observation.other)
        previous_level = estimated_level(self.belief)
        distances = matched = None
        if self._predictions is not None:
            step = observation.step
            n = min(settings.belief.window_steps, step - self._decision_step, self._predictions.shape[1])
            real = observation.other_path[step - n : step]
            first = step - n - self._decision_step  # offset of real[0] in the previous predictions
            distances = match_distances(real, self._predictions[:, first : first + n, :])
            matched = best_matches(distances, settings.belief.tie_tolerance)
            self.belief = update_belief(self.belief, distances, settings.belief)
        k_star = estimated_level(self.belief)
        k_fail = least_likely_level(self.belief, k_star)
        if self.mixing:
            self.potential = update_potential(
                self.potential, level_changed=k_star != previous_level, config=settings.mixing
            )
        best, fail_safe = game.trajectories("ego", [game.ego_choice[k_star + 1], game.ego_choice[k_fail + 1]])
        mixed = mix(best, fail_safe, self.potential)
        self._predictions = game.opponent_predictions()
        self._decision_step = observation.step
        self._reference = mixed
        return EgoDecision(
            step=observation.step,
            time_s=observation.time_s,
            belief=self.belief.copy(),
            distances=distances,
            matched=matched,
            estimated_level=k_star,
            fail_level=k_fail,
            potential=self.potential,
            best_level=k_star + 1,
            fail_safe_level=k_fail + 1,
            best=best,
            fail_safe=fail_safe,
            mixed=mixed,
            game=game,
            decision_s=time.perf_counter() - started,
        )

    def act(self, observation: Observation) -> Action:
        """Decide on decision steps, then track the mixed reference for this step."""
        decision = None
        if observation.step % self._decision_steps == 0 or self._reference is None:
            decision = self.decide(observation)
        own = observation.own
        x_ref, u_ref = tracking_reference(
            self._reference, offset=observation.step - self._decision_step, horizon=self._horizon
        )
        result = self.tracker.track(np.array([own.x, own.y, own.theta]), x_ref=x_ref, u_ref=u_ref)
        v, w = result.u
        return Action(v, w, mpc=result, decision=decision)

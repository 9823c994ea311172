"""The ego robot's controller: level-K decisions, level estimation, mixing, MPC tracking (Sec. IV).

Every ``decision.period_s`` the controller plays the level-K game from the current state,
updates its belief about the opponent's level from how the opponent really moved since the
previous decision, and mixes the best response to the estimated level with the fail-safe
response to the least likely one. Between decisions it tracks that reference with the MPC.
``mixing=False`` is the paper's conventional level-K baseline (P_c held at 0); ``safety=True``
is the 'safe' controller: the mixed one with its best and fail-safe responses taken among the
candidates that keep clear of every predicted opponent, and an escape to a track edge kept
available at every step, taken when the next step would lose it (``controllers.safety``).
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
from controllers.kinematics import RobotState
from controllers.levelk import Game, GameModel, summed_ego_levels, summed_reply
from controllers.mixing import mix, update_potential
from controllers.players import Action, Observation
from controllers.records import fast_init
from controllers.rivals import Rival, RivalDecision, observe, still_behind, threat, weights
from controllers.safety import (
    bumper_gap,
    clearance_field,
    clearances,
    constant_velocity_path,
    escape_samples,
    escape_trajectory,
    footprint_reach,
    give_way_gap,
    give_way_side,
    safe_reply,
    state_on,
    turning_lateral,
)
from controllers.trajectories import CandidateLibrary, Trajectory, tracking_reference

if TYPE_CHECKING:
    from controllers.mpc import MpcTracker


EDGE_INSET_M = 0.02
"""How far inside the track edge the ego gives way against several chasers [m]. The MPC holds the
robot's centre inside the edge as a hard bound, so an escape that ends on the edge leaves no room
for a heading error towards the wall: against one chaser the trial ends with its pass, but a second
chaser can take 10 s to pass alongside (0.03 m/s faster), and the ego, held at the edge with its
heading 1e-7 rad towards the wall, stopped and turned on the spot into it (level2+level2 at
0.63 m/s, seed 164)."""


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
    decision_s: wall time of the decision [s]; clearance: the safe controller's smallest predicted
    clearance of the reference it tracks [m] (None for the other controllers); filtered: whether
    its safety filter changed the choice of the mixed controller; giving_way: whether the safe
    controller is giving way (``mixed`` is then its escape to the track edge).

    Against several chasers (controllers/README.md, Several chasers) the fields above are those
    of the most threatening one, ``threat`` (its index among the chasers); ``rivals`` holds every
    chaser's part, ``ego_choices`` the ego's level-0..3 candidates of the summed game (both empty
    against one opponent, where ``game.ego_choice`` is that).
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
    clearance: float | None = None
    filtered: bool = False
    giving_way: bool = False
    threat: int = 0
    rivals: tuple[RivalDecision, ...] = ()
    ego_choices: tuple[int, ...] = ()


class EgoController:
    """The leading robot's mind; ``mixing`` selects the paper's controller or its baseline,
    ``safety`` (with mixing) the safe controller."""

    def __init__(
        self,
        settings: Settings,
        *,
        mixing: bool,
        tracker: MpcTracker,
        model: GameModel | None = None,
        safety: bool = False,
    ):
        if safety and not mixing:
            raise ValueError("the safe controller mixes: safety=True needs mixing=True")
        self.settings = settings
        self.mixing = mixing
        self.safety = safety
        self.kind = "safe" if safety else "mixed" if mixing else "conventional"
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
        self._reference_step = 0
        self._edge: float | None = None  # the safe controller's give-way target [m], when giving way
        self._kept: np.ndarray | None = None  # which edges' escapes the last check found clear
        self.rivals: list[Rival] = []  # one per chaser in a race against several
        self.threat = 0  # the most threatening chaser at the last decision
        self.tracker.reset()

    def decide(self, observation: Observation) -> EgoDecision:
        """Play the game at this step and set the reference to track until the next decision."""
        if observation.others:
            return self._decide_several(observation)
        started = time.perf_counter()
        settings = self.settings
        game = self.model.play(observation.own, observation.other)
        previous_level = estimated_level(self.belief)
        distances = matched = None
        if self._predictions is not None:
            step = observation.step
            # the settings keep decision.period within the predictions (period + N_p <= N_t points)
            n = min(settings.belief.window_steps, step - self._decision_step)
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
        predictions = game.opponent_predictions()
        choices = [game.ego_choice[k_star + 1], game.ego_choice[k_fail + 1]]
        clearance, filtered = None, False
        if self.safety:
            safe_choices, clearance_of = self._safe_choices(game, predictions, observation, (k_star, k_fail))
            filtered = safe_choices != choices
            choices = safe_choices
        best, fail_safe = game.trajectories("ego", choices)
        mixed = mix(best, fail_safe, self.potential)
        if self.safety:
            clearance = float(clearance_of[choices[0]])
            if self.potential > 0.0 and choices[0] != choices[1]:
                mixed_clearance = self._clearance(mixed.points()[None], predictions, observation)[0]
                if mixed_clearance < settings.safety.margin <= clearance:
                    mixed, filtered = best, True  # the blend cuts a corner: track the safe best
                else:
                    clearance = float(mixed_clearance)
        self._predictions = predictions
        self._decision_step = observation.step
        if self._edge is not None:
            mixed = self._escape(observation)
        self._reference = mixed
        self._reference_step = observation.step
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
            clearance=clearance,
            filtered=filtered,
            giving_way=self._edge is not None,
        )

    def _escape(
        self, observation: Observation, edge: float | None = None, state: RobotState | None = None
    ) -> Trajectory:
        """The escape to ``edge`` (default: the one being given way to) from ``state`` (default: now)."""
        s = self.settings
        target = self._edge if edge is None else edge
        return escape_trajectory(
            self.model.library,
            observation.own if state is None else state,
            v_max=s.ego.v_max,
            target_y=target,
            config=s.safety,
        )

    def _guard(self, observation: Observation) -> None:
        """Keep a verified escape: give way now when the escape from the state that the tracked
        reference reaches at the next step would no longer keep clear of the opponent."""
        s = self.settings
        own, other = observation.own, observation.other
        required = give_way_gap((s.ego.v_max, s.opponent.v_max), s.safety)
        if self._edge is not None:
            if bumper_gap(own, other, s.track.robot_size) > required + s.safety.release_gap:
                self._edge = None  # the next decision blocks again
            return
        if self._out_of_reach(observation, required):
            self._kept = None
            return
        ahead = state_on(self._reference, observation.step - self._reference_step + 1)
        clear = self._escape_clearance(observation, ahead, 1) >= required
        if clear.any():
            self._kept = clear
            return
        edge, escape = self._best_escape(observation)
        edges = (s.track.y_min, s.track.y_max)
        kept = self._kept  # the escapes checked clear from here at the previous step
        trusted = self.belief.max() >= s.safety.confident_belief  # the level prediction is trusted
        if trusted and kept is not None and not kept[edges.index(edge)]:
            edge = edges[int(np.argmax(kept))]  # give way along the escape the check found clear
            escape = self._escape(observation, edge)
        self._edge, self._reference = edge, escape
        self._reference_step = observation.step

    def _out_of_reach(self, observation: Observation, required: float) -> bool:
        """Whether no escape check is needed: the opponent, at 1.05 times its top speed (the
        predictions' quintics may overshoot it a little), cannot come within ``required`` [m] of
        the ego's back within ``backup_s`` + 2 steps while the ego keeps its current forward speed
        (every escape accelerates); the footprints counted turned by 45 deg."""
        return self._out_of_reach_of(observation.own, observation.other, required)

    def _out_of_reach_of(self, own: RobotState, other: RobotState, required: float) -> bool:
        """``_out_of_reach`` for the ego at ``own`` and one opponent at ``other``."""
        s = self.settings
        horizon = s.safety.backup_s + 2 * s.trial.dt
        closing = max(s.opponent.v_max * 1.05 - own.velocity()[0], 0.0)
        reach = footprint_reach(s.track.robot_size)
        return own.x - other.x - reach - closing * horizon > required + 0.05

    def _escape_clearance(self, observation: Observation, start: RobotState, lead: int) -> np.ndarray:
        """(2,) smallest clearance [m] of the escapes to the low and the high track edge from
        ``start`` (the ego ``lead`` steps from now) against the opponent's predictions."""
        return self._escape_clearance_against(
            observation.step, start, lead, observation.other, self._predictions, estimated_level(self.belief)
        )

    def _escape_clearance_against(
        self, step: int, start: RobotState, lead: int, other: RobotState, predictions: np.ndarray, level: int
    ) -> np.ndarray:
        """``_escape_clearance`` at ``step`` against one opponent now at ``other``: its
        constant-velocity path and ``predictions[level]`` (its predictions of the last decision)."""
        s = self.settings
        n = max(2, round(s.safety.backup_s / s.trial.dt) + 1)
        edges = (s.track.y_min, s.track.y_max)
        samples = escape_samples(self.model.library, start, v_max=s.ego.v_max, targets=edges, config=s.safety)
        paths = samples[:, 0, :n]
        n = paths.shape[1]
        cv = constant_velocity_path(other, lead + n, s.trial.dt)[lead:]
        cv[:, 1] = np.clip(cv[:, 1], s.track.y_min, s.track.y_max)
        first = step - self._decision_step + lead
        index = np.minimum(first + np.arange(n), predictions.shape[1] - 1)
        levels = predictions[:, index]
        opponent = np.concatenate((levels[[level]], cv[None]))
        return clearances(paths, opponent, s.track.robot_size)

    def _best_escape(self, observation: Observation) -> tuple[float, Trajectory]:
        """The escape to the track edge on the ego's side of where the opponent's current speed and
        turn rate take it within ``watch_s`` (a turning opponent is where it is heading, not where
        its heading points now); but never across the opponent's nose while their centres are
        closer along the track than the footprints can reach (side * sqrt 2, any headings): then
        the edge on the ego's side of where the opponent is now (the same edge whenever going to
        the other one would not cross it)."""
        return self._best_escape_from(observation, observation.other)

    def _best_escape_from(self, observation: Observation, other: RobotState) -> tuple[float, Trajectory]:
        """``_best_escape`` from one opponent now at ``other``."""
        s = self.settings
        own = observation.own
        close = own.x - other.x < footprint_reach(s.track.robot_size)
        edge = give_way_side(own.y, other.y if close else turning_lateral(other, s.safety.watch_s), s.track)
        return edge, self._escape(observation, edge)

    def _clearance(self, paths: np.ndarray, predictions: np.ndarray, observation: Observation) -> np.ndarray:
        """Smallest clearance [m] of (K, N_t, 2) ego paths against the opponent's predictions: the
        estimated level's and its constant-velocity path over ``horizon_s``, the two other levels'
        over ``other_levels_s`` (a less likely level's plan far ahead is speculation)."""
        return self._clearance_against(paths, predictions, observation.other, estimated_level(self.belief))

    def _clearance_against(
        self, paths: np.ndarray, predictions: np.ndarray, other: RobotState, level: int
    ) -> np.ndarray:
        """``_clearance`` against one opponent now at ``other`` whose estimated level is ``level``."""
        safety, dt, size = self.settings.safety, self.settings.trial.dt, self.settings.track.robot_size
        n = min(paths.shape[1], max(1, round(safety.horizon_s / dt)) + 1)
        m = min(n, max(1, round(safety.other_levels_s / dt)) + 1)
        opponent = np.concatenate((predictions[:, :n], constant_velocity_path(other, n, dt)[None]))
        field = clearance_field(paths[:, :n], opponent, size)  # (K, levels + 1, n)
        others = [k for k in range(len(predictions)) if k != level]
        field[:, others, m:] = np.inf  # a less likely level counts over its first m samples only
        return field.min(axis=(1, 2))

    def _safe_choices(
        self, game: Game, predictions: np.ndarray, observation: Observation, levels: tuple[int, int]
    ) -> tuple[list[int], np.ndarray]:
        """The ego's safe best responses to the opponent levels ``levels`` (k*, k_fail), and every
        candidate's clearance [m]."""
        clearance = self._clearance(game.candidate_positions("ego"), predictions, observation)
        safe = clearance >= self.settings.safety.margin
        rows = [game.reward[game.opponent_choice[k]] for k in levels]
        return [safe_reply(row, safe, clearance) for row in rows], clearance

    def _decide_several(self, observation: Observation) -> EgoDecision:
        """``decide`` against several chasers: one game, belief and P_c per chaser; the best and
        fail-safe responses of the summed game; P_c of the most threatening chaser."""
        started = time.perf_counter()
        s = self.settings
        own = observation.own
        chasers = (observation.other, *observation.others)
        paths = (observation.other_path, *observation.others_paths)
        if len(self.rivals) != len(chasers):
            self.rivals = [Rival() for _ in chasers]
        games = [self.model.play(own, chaser) for chaser in chasers]
        parts = tuple(
            observe(
                rival,
                game,
                path,
                step=observation.step,
                previous_step=self._decision_step,
                mixing=self.mixing,
                settings=s,
            )
            for rival, game, path in zip(self.rivals, games, paths, strict=True)
        )
        t = threat(own, chasers)
        self.threat = t
        behind = still_behind(own, chasers)  # a chaser that got past is out of the game
        levels = {i: parts[i].estimated_level for i in behind}
        rows_best = [games[i].reward[games[i].opponent_choice[levels[i]]] for i in behind]
        levels[t] = parts[t].fail_level
        rows_fail = [games[i].reward[games[i].opponent_choice[levels[i]]] for i in behind]
        potential = parts[t].potential
        weight = weights(own, chasers, behind, t)
        choices = [summed_reply(rows_best, weight), summed_reply(rows_fail, weight)]
        clearance, filtered = None, False
        if self.safety:
            clearance_of = self._clearance_all(games[0].candidate_positions("ego"), chasers)
            safe = clearance_of >= s.safety.margin
            safe_choices = [
                safe_reply(
                    np.sum([w * row for w, row in zip(weight, rows, strict=True)], axis=0), safe, clearance_of
                )
                for rows in (rows_best, rows_fail)
            ]
            filtered = safe_choices != choices
            choices = safe_choices
        best, fail_safe = games[t].trajectories("ego", choices)  # the ego's candidates, from any game
        mixed = mix(best, fail_safe, potential)
        if self.safety:
            clearance = float(clearance_of[choices[0]])
            if potential > 0.0 and choices[0] != choices[1]:
                mixed_clearance = self._clearance_all(mixed.points()[None], chasers)[0]
                if mixed_clearance < s.safety.margin <= clearance:
                    mixed, filtered = best, True
                else:
                    clearance = float(mixed_clearance)
        self._decision_step = observation.step
        if self._edge is not None:
            mixed = self._escape(observation)
        self._reference = mixed
        self._reference_step = observation.step
        part = parts[t]
        return EgoDecision(
            step=observation.step,
            time_s=observation.time_s,
            belief=part.belief,
            distances=part.distances,
            matched=part.matched,
            estimated_level=part.estimated_level,
            fail_level=part.fail_level,
            potential=potential,
            best_level=part.estimated_level + 1,
            fail_safe_level=part.fail_level + 1,
            best=best,
            fail_safe=fail_safe,
            mixed=mixed,
            game=games[t],
            decision_s=time.perf_counter() - started,
            clearance=clearance,
            filtered=filtered,
            giving_way=self._edge is not None,
            threat=t,
            rivals=parts,
            ego_choices=summed_ego_levels([games[i] for i in behind], weight),
        )

    def _clearance_all(self, paths: np.ndarray, chasers: tuple[RobotState, ...]) -> np.ndarray:
        """Smallest clearance [m] of (K, N_t, 2) ego paths against every chaser's predictions and
        constant-velocity path (``_clearance`` per chaser, with its own estimated level)."""
        return np.min(
            [
                self._clearance_against(paths, rival.predictions, chaser, estimated_level(rival.belief))
                for rival, chaser in zip(self.rivals, chasers, strict=True)
            ],
            axis=0,
        )

    def _guard_several(self, observation: Observation) -> None:
        """``_guard`` against several chasers: an escape counts as clear when it keeps clear of
        every chaser within reach; giving way goes to the side of the nearest chaser still behind
        (the smallest bumper gap), and ends once every chaser still behind has fallen back and
        every one that got past is ``release_gap`` ahead (its back to the ego's front): one that
        has just got past is still alongside, and turning back into the lane would hit it."""
        s = self.settings
        own = observation.own
        chasers = (observation.other, *observation.others)
        size = s.track.robot_size
        required = give_way_gap((s.ego.v_max, s.opponent.v_max), s.safety)
        behind = still_behind(own, chasers)
        if self._edge is not None:
            fallen_back = all(
                bumper_gap(own, chasers[i], size) > required + s.safety.release_gap for i in behind
            )
            passed = [c for c in chasers if c.x > own.x]
            if fallen_back and all(bumper_gap(c, own, size) > s.safety.release_gap for c in passed):
                self._edge = None
            return
        near = [i for i, chaser in enumerate(chasers) if not self._out_of_reach_of(own, chaser, required)]
        if not near:
            self._kept = None
            return
        ahead = state_on(self._reference, observation.step - self._reference_step + 1)
        clear = np.ones(2, dtype=bool)
        for i in near:
            rival = self.rivals[i]
            clear &= (
                self._escape_clearance_against(
                    observation.step, ahead, 1, chasers[i], rival.predictions, estimated_level(rival.belief)
                )
                >= required
            )
        if clear.any():
            self._kept = clear
            return
        nearest = min(behind, key=lambda i: (round(bumper_gap(own, chasers[i], size), 9), i))
        edge, escape = self._best_escape_from(observation, chasers[nearest])
        edges = (s.track.y_min, s.track.y_max)
        kept = self._kept
        trusted = self.rivals[nearest].belief.max() >= s.safety.confident_belief
        if trusted and kept is not None and not kept[edges.index(edge)]:
            edge = edges[int(np.argmax(kept))]
        edge += EDGE_INSET_M if edge == s.track.y_min else -EDGE_INSET_M
        self._edge, self._reference = edge, self._escape(observation, edge)
        self._reference_step = observation.step

    def act(self, observation: Observation) -> Action:
        """Decide on decision steps, then track the mixed reference for this step."""
        decision = None
        if observation.step % self._decision_steps == 0 or self._reference is None:
            decision = self.decide(observation)
        if self.safety:
            if observation.others:
                self._guard_several(observation)
            else:
                self._guard(observation)
        own = observation.own
        x_ref, u_ref = tracking_reference(
            self._reference, offset=observation.step - self._reference_step, horizon=self._horizon
        )
        result = self.tracker.track(np.array([own.x, own.y, own.theta]), x_ref=x_ref, u_ref=u_ref)
        v, w = result.u
        return Action(v, w, mpc=result, decision=decision, giving_way=self._edge is not None)

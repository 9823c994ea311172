"""The ego against several chasers: the summed game, the most threatening chaser, its fail-safe and
P_c, and the chasers' check against each other."""

from __future__ import annotations

import numpy as np
import pytest

from app.bench.decisions import random_chasers, random_states
from app.race.multi import MultiTrial
from app.race.players import Workshop, parse_race
from controllers.config import Settings
from controllers.ego import EgoController
from controllers.kinematics import RobotState
from controllers.levelk import Game, play, play_numpy, summed_ego_levels, summed_reply
from controllers.opponents import CHASER_MARGIN_M, keep_clear_speed
from controllers.players import Observation
from controllers.rivals import DISCOUNT_M, still_behind, threat, weights

SETTINGS = Settings()


def test_the_summed_reply_minimises_the_sum_of_the_rewards_by_hand():
    # alone, opponent A makes the ego pick 0 (1 < 2 < 3) and B pick 2 (0.5 < 2.2 < 3);
    # together the sums are 4, 4.2, 3.5: candidate 2
    a = np.array([1.0, 2.0, 3.0])
    b = np.array([3.0, 2.2, 0.5])
    assert summed_reply([a]) == 0 and summed_reply([b]) == 2
    assert summed_reply([a, b]) == 2
    c = np.array([0.0, -0.5, 1.0])  # 4, 3.7, 4.5: candidate 1
    assert summed_reply([a, b, c]) == 1
    # B weighted by a half: 2.5, 3.1, 3.25: candidate 0
    assert summed_reply([a, b], [1.0, 0.5]) == 0


def test_a_chaser_farther_back_than_the_threat_weighs_less_by_hand():
    ego = RobotState(5.0, 1.5, 0.0)
    chasers = (RobotState(4.5, 1.0, 0.0), RobotState(3.5, 2.0, 0.0), RobotState(4.5, 2.0, 0.0))
    # the threat (0.5 m to pass) and the one level with it: 1; a metre farther back: e^-1
    assert DISCOUNT_M == 1.0
    assert weights(ego, chasers, [0, 1, 2], 0) == pytest.approx([1.0, np.exp(-1.0), 1.0], abs=1e-15)
    assert weights(ego, chasers, [1, 2], 2) == pytest.approx([np.exp(-1.0), 1.0], abs=1e-15)


def test_summed_rewards_within_the_nanometre_grid_tie_to_the_lowest_index():
    a = np.array([1.0 + 2e-10, 1.0, 5.0])  # 1.0000000002 and 1 round alike
    b = np.array([1.0, 1.0, 5.0])
    assert summed_reply([a, b]) == 0  # 2.0000000002 and 2 tie: the lowest index, not the smaller
    assert summed_reply([a, np.array([0.0, 0.0, -5.0])]) == 2  # 1.0000000002, 1, 0
    assert summed_reply([np.array([1.0, 1.0 - 2e-9]), np.zeros(2)]) == 1  # 2 nm apart: no tie


def _game(reward, stationary, opponent_choice) -> Game:
    return Game(None, None, None, np.array(reward), tuple(opponent_choice), (), np.array(stationary))


def test_the_summed_levels_of_two_hand_made_games():
    # R^o[i_opp, i_ego] of two opponents over 2 ego candidates; the opponents' own level-0/1/2
    # choices are given (their two-robot games). Ego level 0: stationary rows 1+0, 0+2 -> [1, 2]
    # -> 0. Level k: rows of each opponent's level k-1 choice.
    first = _game([[4.0, 1.0], [0.0, 2.0]], [1.0, 0.0], (0, 1, 0))
    second = _game([[1.0, 3.0], [2.0, 0.0]], [0.0, 2.0], (1, 0, 1))
    # level 1: first row 0 [4, 1] + second row 1 [2, 0] = [6, 1] -> 1
    # level 2: first row 1 [0, 2] + second row 0 [1, 3] = [1, 5] -> 0
    # level 3: first row 0 [4, 1] + second row 1 [2, 0] = [6, 1] -> 1
    assert summed_ego_levels([first, second]) == (0, 1, 0, 1)
    # with one game, its own level-k chain: stationary [1, 0] -> 1; rows 0, 1, 0 -> 1, 0, 1
    assert summed_ego_levels([first]) == (1, 1, 0, 1)


def test_one_game_summed_is_that_games_own_ego_choice():
    model = Workshop(SETTINGS).model
    for ego, opponent in random_states(SETTINGS, 200, seed=3):
        game = play(model, ego=ego, opponent=opponent)
        assert summed_ego_levels([game]) == game.ego_choice


def test_threat_is_the_chaser_still_behind_nearest_to_passing():
    ego = RobotState(5.0, 1.5, 0.0)
    chasers = (RobotState(4.0, 1.0, 0.0), RobotState(4.5, 2.0, 0.0), RobotState(5.2, 1.5, 0.0))
    assert threat(ego, chasers) == 1  # 0.5 m to pass; the third got past already
    assert threat(ego, (RobotState(4.5, 1.0, 0.0), RobotState(4.5, 2.0, 0.0))) == 0  # a tie: the first
    assert threat(ego, (RobotState(5.5, 1.0, 0.0), RobotState(6.0, 2.0, 0.0))) == 0  # none behind: nearest


def _two_chaser_decision(controller: str, ego: RobotState, a: RobotState, b: RobotState):
    workshop = Workshop(SETTINGS)
    controller_ = workshop.ego(controller)
    path_a, path_b = np.array([[a.x, a.y]]), np.array([[b.x, b.y]])
    return controller_.decide(Observation(0, 0.0, ego, a, path_a, (b,), (path_b,))), workshop.model


@pytest.mark.parametrize("near", [0, 1])
def test_best_and_fail_safe_answer_the_sum_with_the_threats_least_likely_level(near):
    # First decision: both beliefs even, so k* = 0 and k_fail = 1 for both chasers. Best: the sum
    # of both level-0 rows; fail-safe: the nearer chaser's level-1 row plus the other's level-0.
    ego = RobotState(3.0, 1.5, 0.0, 0.55)
    close, far = RobotState(2.4, 1.0, 0.05, 0.6), RobotState(1.5, 2.0, -0.1, 0.6)
    a, b = (close, far) if near == 0 else (far, close)
    decision, model = _two_chaser_decision("mixed", ego, a, b)
    games = [play_numpy(model, ego=ego, opponent=o) for o in (a, b)]  # the independent numpy path

    def row(i, level):
        return games[i].reward[games[i].opponent_choice[level]]

    other = 1 - near
    w = np.ones(2)
    w[other] = np.exp(-0.9)  # 1.5 m to pass against the threat's 0.6 m
    best = int(np.argmin(np.rint((w[0] * row(0, 0) + w[1] * row(1, 0)) * 1e9)))
    fail = int(np.argmin(np.rint((w[near] * row(near, 1) + w[other] * row(other, 0)) * 1e9)))
    unweighted = int(np.argmin(np.rint((row(0, 0) + row(1, 0)) * 1e9)))
    assert best != unweighted  # these states tell the weighted sum from the plain one
    assert decision.threat == near
    assert (decision.estimated_level, decision.fail_level) == (0, 1)
    candidates = games[0].trajectories("ego", [best, fail])
    assert np.allclose(decision.best.points(), candidates[0].points(), rtol=0, atol=1e-12)
    assert np.allclose(decision.fail_safe.points(), candidates[1].points(), rtol=0, atol=1e-12)
    assert decision.potential == pytest.approx(0.05)  # P_c after the first decision
    assert len(decision.rivals) == 2


def test_the_mixed_reference_uses_the_threatening_chasers_potential():
    workshop = Workshop(SETTINGS)
    decisions = []
    race = MultiTrial(
        SETTINGS, ego=workshop.ego("mixed"), chasers=workshop.chasers(parse_race("level0+level2")), seed=4
    )
    for _ in range(150):
        record = race.step()
        if record.ego_action.decision is not None:
            decisions.append(record.ego_action.decision)
        if race.finished:
            break
    differing = [d for d in decisions if d.rivals[0].potential != d.rivals[1].potential]
    assert differing, "the two chasers' potentials never differed in this race"
    for d in decisions:
        assert d.potential == d.rivals[d.threat].potential
        expected = d.best.blend(d.fail_safe, d.potential)
        if not d.giving_way:
            assert np.allclose(d.mixed.points(), expected.points(), rtol=0, atol=1e-12)


def test_the_safe_controller_checks_its_candidates_against_every_chaser():
    # chaser b sits right behind the ego's lane; a is far away and harmless alone
    ego = RobotState(3.0, 1.5, 0.0, 0.55)
    a, b = RobotState(0.5, 2.2, 0.0, 0.5), RobotState(2.55, 1.5, 0.0, 0.61)
    workshop = Workshop(SETTINGS)
    safe = workshop.ego("safe")
    both = safe.decide(Observation(0, 0.0, ego, a, np.array([[a.x, a.y]]), (b,), (np.array([[b.x, b.y]]),)))
    alone = workshop.ego("safe").decide(Observation(0, 0.0, ego, b, np.array([[b.x, b.y]])))
    # against both, the clearance of what it tracks is no larger than against b alone
    assert both.clearance == pytest.approx(alone.clearance, abs=1e-12) or both.clearance < alone.clearance
    positions = both.game.candidate_positions("ego")
    each = [
        safe._clearance_against(positions, r.predictions, o, 0)
        for r, o in zip(safe.rivals, (a, b), strict=True)
    ]
    assert np.array_equal(safe._clearance_all(positions, (a, b)), np.minimum(*each))


def test_a_chaser_brakes_to_the_fastest_share_that_keeps_clear_by_hand():
    # Two circles around 0.3 m squares touch when their centres are 0.3 sqrt 2 = 0.4243 m apart.
    # 0.7 m behind a stopped chaser, same lane: over 1 s at 0.6 m/s it ends 0.1 m from it, at 0.45
    # 0.25 m, at 0.3 0.4 m (all closer than 0.4243); at 0.15 m/s 0.55 m: clear
    own = RobotState(0.0, 1.5, 0.0, 0.6)
    assert CHASER_MARGIN_M == 0.0
    assert keep_clear_speed(own, 0.6, 0.0, (RobotState(0.7, 1.5, 0.0, 0.0),), SETTINGS) == pytest.approx(0.15)
    # 0.5 m behind: 0.15 m/s ends 0.35 m away, so it stops (0.5 m)
    assert keep_clear_speed(own, 0.6, 0.0, (RobotState(0.5, 1.5, 0.0, 0.0),), SETTINGS) == 0.0
    # 0.45 m across: the circles never touch, full speed
    assert keep_clear_speed(own, 0.6, 0.0, (RobotState(0.5, 1.95, 0.0, 0.0),), SETTINGS) == 0.6
    # a chaser turning towards this one's lane is predicted on its arc: 0.6 m across, 0.5 m ahead,
    # heading down at 0.5 m/s and turning: it crosses the lane, so this one slows
    crossing = RobotState(0.8, 2.1, -np.pi / 2, 0.5, 0.3)
    assert keep_clear_speed(own, 0.6, 0.0, (crossing,), SETTINGS) < 0.6


def test_a_chaser_ahead_does_not_brake_into_the_one_behind():
    # a faster chaser 0.5 m behind is within 0.4243 m after the first step whatever this one
    # does (0.5 - 0.2 (0.9 - v) <= 0.38 m): no share stays clear longer, so the fastest
    own = RobotState(0.0, 1.5, 0.0, 0.3)
    behind = RobotState(-0.5, 1.5, 0.0, 0.9)
    assert keep_clear_speed(own, 0.3, 0.0, (behind,), SETTINGS) == 0.3


def test_the_bench_states_of_several_chasers_keep_the_first_chaser():
    pairs = random_states(SETTINGS, 5)
    races = random_chasers(SETTINGS, pairs, 2)
    assert [r[0] for r in races] == [p[1] for p in pairs]
    assert all(len(r) == 3 and all(c.x < p[0].x for c in r) for r, p in zip(races, pairs, strict=True))


def test_an_ego_against_one_chaser_keeps_no_rivals():
    ego = EgoController(SETTINGS, mixing=True, tracker=Workshop(SETTINGS).tracker("ego"))
    o = RobotState(-1.0, 1.2, 0.0, 0.5)
    d = ego.decide(Observation(0, 0.0, RobotState(0.0, 1.5, 0.0, 0.5), o, np.array([[o.x, o.y]])))
    assert (d.rivals, d.ego_choices, d.threat, ego.rivals) == ((), (), 0, [])


def _acted(chasers: tuple[RobotState, ...]):
    """A fresh safe controller after its first step against ``chasers``."""
    ego_state = RobotState(3.0, 1.5, 0.0, 0.55)
    safe = Workshop(SETTINGS).ego("safe")
    paths = tuple(np.array([[c.x, c.y]]) for c in chasers)
    action = safe.act(Observation(0, 0.0, ego_state, chasers[0], paths[0], chasers[1:], paths[1:]))
    return safe, action


def test_the_escape_check_covers_every_chaser():
    far = RobotState(0.0, 1.0, 0.0, 0.5)  # 3 m back: out of reach
    right_behind = RobotState(2.62, 1.5, 0.0, 0.61)  # in the ego's lane, 0.08 m bumper gap
    alone_far, _ = _acted((far,))
    alone_near, _ = _acted((right_behind,))
    assert alone_far._edge is None and alone_near._edge is not None  # only the near one makes it give way
    for chasers in ((far, right_behind), (right_behind, far)):
        both, action = _acted(chasers)
        assert action.giving_way
        # the same edge, EDGE_INSET_M inside it
        assert both._edge == pytest.approx(alone_near._edge + (0.02 if alone_near._edge < 1.5 else -0.02))


def test_giving_way_at_the_wall_while_a_second_chaser_passes_alongside_keeps_driving():
    # level2+level2 at 0.63 m/s, seed 164: the ego gave way at the edge for 10 s while the second
    # chaser passed alongside; with the escape ending on the MPC's hard bound it stopped at 24.0 s
    # and turned on the spot into that chaser
    settings = Settings().with_overrides(["opponent.v_max=0.63"])
    workshop = Workshop(settings)
    race = MultiTrial(
        settings, ego=workshop.ego("safe"), chasers=workshop.chasers(parse_race("level2+level2")), seed=164
    )
    stopped = 0
    while not race.finished:
        step = race.step()
        stopped += step.ego_action.v < 0.05 and step.time_s > 1.0
    assert race.outcome != "collision" and stopped == 0


def test_giving_way_ends_only_once_a_chaser_that_got_past_is_clear_ahead():
    far = RobotState(0.0, 1.0, 0.0, 0.5)  # 3 m back: fallen back far enough
    right_behind = RobotState(2.62, 1.5, 0.0, 0.61)  # makes the ego give way
    safe, action = _acted((right_behind, far))
    assert action.giving_way
    ego_state = RobotState(3.0, 1.2, 0.0, 0.55)
    reach = 0.15  # half a side of a footprint facing along x [m]
    release = SETTINGS.safety.release_gap
    for step, (gap, released) in enumerate(
        ((0.05, False), (release - 0.01, False), (release + 0.01, True)), 1
    ):
        # its back ``gap`` ahead of the ego's front, beside the ego's lane
        passed = RobotState(ego_state.x + 2 * reach + gap, 1.6, 0.0, 0.61)
        paths = (np.array([[right_behind.x, 1.5], [passed.x, passed.y]]), np.array([[far.x, far.y]] * 2))
        action = safe.act(
            Observation(step, step * 0.2, ego_state, passed, paths[0][: step + 1], (far,), (paths[1],))
        )
        assert action.giving_way is not released, gap


def test_a_threat_a_few_centimetres_nearer_is_the_threat_and_a_level_chaser_is_still_behind():
    ego = RobotState(5.0, 1.5, 0.0)
    # 0.60 and 0.55 m to pass: the second is nearer (both round to the same whole metre)
    assert threat(ego, (RobotState(4.40, 1.0, 0.0), RobotState(4.45, 2.0, 0.0))) == 1
    level = RobotState(5.0, 1.0, 0.0)  # level with the ego: not past (past is strictly ahead)
    assert still_behind(ego, (RobotState(5.3, 2.0, 0.0), level)) == [1]


def test_each_chasers_belief_and_potential_evolve_as_against_that_chaser_alone():
    # The ego against chasers A and B records, per chaser, what a two-robot ego against that chaser
    # alone decides from the same paths: belief (eq. 10), matches, k*, k_fail and P_c.
    workshop = Workshop(SETTINGS)
    several, alone = workshop.ego("mixed"), workshop.ego("mixed")
    rng = np.random.default_rng(7)
    ego = RobotState(3.0, 1.5, 0.0, 0.55)
    a0, b0 = np.array([1.8, 1.2]), np.array([0.6, 2.0])
    path_a, path_b = [a0], [b0]
    compared = 0
    for step in range(0, 26):
        if step:
            path_a.append(path_a[-1] + [0.12, rng.uniform(-0.05, 0.05)])
            path_b.append(path_b[-1] + [0.12, rng.uniform(-0.05, 0.05)])
        a = RobotState(*path_a[-1], 0.0, 0.6)
        b = RobotState(*path_b[-1], 0.0, 0.6)
        own = RobotState(ego.x + 0.11 * step, ego.y, 0.0, 0.55)
        if step % 5:
            continue
        pa, pb = np.array(path_a), np.array(path_b)
        both = several.decide(Observation(step, step * 0.2, own, a, pa, (b,), (pb,)))
        one = alone.decide(Observation(step, step * 0.2, own, a, pa))
        part = both.rivals[0]
        assert np.array_equal(part.belief, one.belief)
        assert (part.estimated_level, part.fail_level, part.potential) == (
            one.estimated_level,
            one.fail_level,
            one.potential,
        )
        assert (part.distances is None) == (one.distances is None)
        if one.distances is not None:
            assert np.array_equal(part.distances, one.distances) and np.array_equal(part.matched, one.matched)
            compared += 1
        assert part.game.opponent_choice == one.game.opponent_choice
    assert compared == 5
    assert not np.array_equal(several.rivals[0].belief, several.rivals[1].belief)

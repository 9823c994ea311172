"""The ego controller on its own: its kind, and the model it builds when given none."""

import numpy as np
import pytest

from app.race.players import Workshop
from app.race.trial import initial_states
from controllers.config import Settings
from controllers.ego import EgoController
from controllers.mpc import MpcTracker
from controllers.players import Observation

SETTINGS = Settings()


@pytest.mark.parametrize("mixing, kind", [(True, "mixed"), (False, "conventional")])
def test_an_ego_without_a_given_model_builds_its_own_and_decides_alike(mixing, kind):
    s = SETTINGS
    tracker = MpcTracker(limits=s.ego, track=s.track, config=s.mpc, dt=s.trial.dt)
    own = EgoController(s, mixing=mixing, tracker=tracker)
    shared = Workshop(s).ego(kind)
    assert own.kind == shared.kind == kind and own.mixing is mixing
    assert own.model is not shared.model and own.model.library.count == 9
    ego, opponent = initial_states(s, 3)
    observation = Observation(0, 0.0, ego, opponent, np.array([[opponent.x, opponent.y]]))
    mine, theirs = own.decide(observation), shared.decide(observation)
    assert mine.game.ego_choice == theirs.game.ego_choice
    assert np.array_equal(mine.mixed.points(), theirs.mixed.points())
    assert mine.potential == theirs.potential == (0.05 if mixing else 0.0)

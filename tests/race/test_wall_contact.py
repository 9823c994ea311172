"""Wall contact: the turned footprint touching a wall line, per step and per trial (hand-computed).

The walls are drawn half a robot outside the centres' range: y = 2.35 + 0.15 = 2.5 m (left, +y)
and y = 0.65 - 0.15 = 0.5 m (right). A 0.3 m square turned by theta reaches
0.15 (|cos theta| + |sin theta|) m across the track from its centre.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from app.race.players import Workshop, parse_opponent
from app.race.telemetry import tick_row
from app.race.trial import Trial
from app.race.world import wall_contact
from controllers.config import Settings, TrackConfig
from controllers.human import InputScript
from controllers.kinematics import RobotState

TRACK = TrackConfig()


@pytest.mark.parametrize(
    ("y", "theta", "side"),
    [
        (2.35, 0.0, 1),  # held at the bound, heading along the track: its edge lies on the wall line
        (2.34, 0.0, 0),  # 1 cm short of it
        (2.35 - 0.06, math.pi / 4, 1),  # 45 degrees: reaches 0.2121 m, 2.29 + 0.2121 >= 2.5
        (2.35 - 0.07, math.pi / 4, 0),  # 2.28 + 0.2121 = 2.4921 < 2.5
        (0.65, math.pi / 2, -1),  # facing the left wall from the right one, at the bound
        (0.70, -math.pi / 2, 0),  # 0.70 - 0.15 = 0.55 > 0.5
        (0.70, 2.0, 0),  # reach 0.15 (0.4161 + 0.9093) = 0.1988: 0.70 - 0.1988 = 0.5012, not yet
        (0.69, 2.0, -1),  # 0.69 - 0.1988 = 0.4912 <= 0.5
    ],
)
def test_contact_is_the_turned_footprint_reaching_a_wall_line(y, theta, side):
    assert wall_contact(RobotState(3.0, y, theta, 0.5), TRACK) == side


def _into_the_wall() -> InputScript:
    """Full throttle; full left from 0.5 s to 2.0 s (1.5 rad: the robot faces the left wall), then
    the wheel centred, so it drives on into the wall."""
    t = np.array([0.0, 0.5, 2.0])
    return InputScript(t, np.array([0.0, 1.0, 0.0]), np.ones(3), np.zeros(3))


def _race(settings: Settings, controller: str = "mixed"):
    workshop = Workshop(settings)
    driver = workshop.opponent(parse_opponent("scripted:wall"), script=_into_the_wall())
    trial = Trial(settings, ego=workshop.ego(controller), opponent=driver, seed=3)
    records = []
    result = trial.run(on_step=records.append)
    return trial, records, result


def _own_contact(state: RobotState) -> int:
    reach = 0.15 * (abs(math.cos(state.theta)) + abs(math.sin(state.theta)))
    return 1 if state.y + reach >= 2.5 - 1e-9 else -1 if state.y - reach <= 0.5 + 1e-9 else 0


def test_a_robot_steered_into_the_wall_is_in_contact_at_every_step_it_touches():
    settings = Settings().with_overrides(["trial.duration_s=8"])
    _, records, result = _race(settings)
    expected = [_own_contact(r.opponent) for r in records]
    assert [r.wall_contact[1] for r in records] == expected
    assert [tick_row(r)["wall_contact"] for r in records] == expected
    touching = [r.step for r in records if r.wall_contact[1]]
    # it reaches the wall and stays pinned there, facing it, to the end (the model's physics)
    assert touching and touching == list(range(touching[0], records[-1].step + 1))
    assert all(records[k].wall_contact[1] == 1 for k in touching)
    assert result.wall_contact_steps == len(touching) == result.to_dict()["wall_contact_steps"]
    assert records[0].wall_contact[1] == 0  # it starts well inside the track


def test_contact_of_a_sub_stepped_robot_counts_any_sub_step():
    settings = Settings().with_overrides(["trial.duration_s=4", "trial.human_substeps=4"])
    trial, records, result = _race(settings, controller="conventional")
    assert result.wall_contact_steps == sum(1 for r in records if r.wall_contact[1])
    # the step's end pose in contact implies the step is (its last sub-step is that pose)
    assert all(r.wall_contact[1] for r in records if _own_contact(r.opponent))
    assert result.wall_contact_steps > 0

"""The participant's chase camera keeps both robots in view, also when their robot faces a wall.

The projection here is a pinhole camera written out from the camera's pose (position, look-at
point, up) and its vertical field of view, not the camera code's own geometry: a point is in
view when it lies in front of the camera and its image coordinates are within the frame.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from app.race.players import Workshop, parse_opponent
from app.race.trial import Trial
from app.viz.scene import (
    CHASE_FOV_RAD,
    ROBOT_HEIGHT_M,
    CameraPose,
    Pose,
    chase_camera,
    follow_heading,
    race_camera,
)
from controllers.config import Settings
from controllers.human import InputScript


def image_points(camera: CameraPose, points: np.ndarray, fov: float, aspect: float) -> np.ndarray:
    """(N, 3): image x / (tan(fov/2) aspect), image y / tan(fov/2) and depth of each point [m]."""
    position, target, up = (np.asarray(v, dtype=float) for v in (camera.position, camera.look_at, camera.up))
    forward = (target - position) / np.linalg.norm(target - position)
    right = np.cross(forward, up)
    right /= np.linalg.norm(right)
    true_up = np.cross(right, forward)
    d = points - position
    depth = d @ forward
    half = math.tan(fov / 2)
    return np.column_stack(((d @ right) / depth / (half * aspect), (d @ true_up) / depth / half, depth))


def corners(pose: Pose, size: float = 0.3) -> np.ndarray:
    """The 8 corners of a robot's box [m]."""
    c, s, h = math.cos(pose.theta), math.sin(pose.theta), size / 2
    out = []
    for lx, ly in ((h, h), (-h, h), (-h, -h), (h, -h)):
        for z in (0.0, ROBOT_HEIGHT_M):
            out.append((pose.x + lx * c - ly * s, pose.y + lx * s + ly * c, z))
    return np.array(out)


def in_view(camera: CameraPose, pose: Pose, fov: float, aspect: float) -> bool:
    image = image_points(camera, corners(pose), fov, aspect)
    return bool(np.all(image[:, 2] > 0) and np.all(np.abs(image[:, :2]) <= 1.0))


def test_the_projection_of_this_test_is_a_pinhole():
    # a camera at the origin looking along +x: a point 2 m ahead, 1 m left and 0.5 m up lies at
    # tan = 0.5 and 0.25 of the axis
    camera = CameraPose(position=(0.0, 0.0, 0.0), look_at=(1.0, 0.0, 0.0))
    image = image_points(camera, np.array([[2.0, 1.0, 0.5]]), math.radians(90), 1.0)
    assert image[0] == pytest.approx([-0.5, 0.25, 2.0])  # left of the axis is negative image x


def _into_the_wall_race():
    """A scripted participant: full throttle, full left from 0.5 s to 2.0 s (86 degrees, facing
    the left wall), then the wheel centred: pinned at the wall to the end (8 s)."""
    settings = Settings().with_overrides(["trial.duration_s=8"])
    workshop = Workshop(settings)
    script = InputScript(np.array([0.0, 0.5, 2.0]), np.array([0.0, 1.0, 0.0]), np.ones(3), np.zeros(3))
    trial = Trial(
        settings,
        ego=workshop.ego("mixed"),
        opponent=workshop.opponent(parse_opponent("scripted:wall"), script=script),
        seed=3,
    )
    records = []
    trial.run(on_step=records.append)
    return settings, records


@pytest.mark.parametrize("aspect", [1000 / 640, 1.0, 16 / 9])
def test_both_robots_stay_in_view_while_the_robot_turns_into_the_wall_and_stays_there(aspect):
    settings, records = _into_the_wall_race()
    heading = 0.0
    lost_by_the_old_camera = 0
    for record in records:
        own = Pose(record.opponent.x, record.opponent.y, record.opponent.theta)
        ego = Pose(record.ego.x, record.ego.y, record.ego.theta)
        heading = follow_heading(heading, own.theta, settings.trial.dt)
        for h in (heading, own.theta):  # the camera's lagging heading, and the robot's own
            camera = race_camera(own, ego, h, settings.track, fov=CHASE_FOV_RAD, aspect=aspect)
            assert in_view(camera, own, CHASE_FOV_RAD, aspect), f"own robot out of view at step {record.step}"
            assert in_view(camera, ego, CHASE_FOV_RAD, aspect), f"ego out of view at step {record.step}"
        old = chase_camera(own, heading)
        lost_by_the_old_camera += not in_view(old, ego, CHASE_FOV_RAD, aspect)
    assert max(r.opponent.theta for r in records) > math.radians(80)  # it did face the wall
    assert any(r.wall_contact[1] == 1 for r in records)
    # the camera that followed the robot's heading lost the ego for most of the pinned time
    assert lost_by_the_old_camera > len(records) / 2


def test_the_camera_is_the_usual_chase_view_when_both_robots_fit_it():
    own, ego = Pose(3.0, 1.5, 0.0), Pose(4.5, 1.5, 0.0)
    camera = race_camera(own, ego, 0.0, Settings().track)
    assert camera.position == pytest.approx((1.0, 1.5, 1.0)) and camera.look_at == pytest.approx(
        (6.0, 1.5, 0.0)
    )


def test_the_camera_turns_at_most_30_degrees_off_the_track():
    own, ego = Pose(3.0, 2.3, 1.5), Pose(4.5, 1.0, 0.0)
    camera = race_camera(own, ego, 1.5, Settings().track)
    dx, dy = (camera.look_at[i] - camera.position[i] for i in (0, 1))
    assert math.degrees(math.atan2(dy, dx)) == pytest.approx(30.0)
    # it looks at the point 3 m ahead along that heading, held at the wall line y = 2.5 m
    assert camera.look_at == pytest.approx((3.0 + 3.0 * math.cos(math.radians(30)), 2.5, 0.0))

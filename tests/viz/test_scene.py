"""Plain geometry of the live view: cameras, belief bars, what a snapshot shows (hand-computed)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from app.viz.scene import (
    Pose,
    RaceSnapshot,
    belief_bars,
    chase_camera,
    polyline_segments,
    segment_colors,
    top_camera,
    track_lines,
)
from controllers.config import TrackConfig


def test_the_chase_camera_sits_behind_and_above_the_robot_looking_along_its_heading():
    camera = chase_camera(Pose(3.0, 1.5, 0.0))
    assert camera.position == (1.0, 1.5, 1.0) and camera.look_at == (6.0, 1.5, 0.0) and camera.up == (0, 0, 1)
    turned = chase_camera(Pose(0.0, 1.0, math.pi / 2))  # heading +y
    assert turned.position == pytest.approx((0.0, -1.0, 1.0)) and turned.look_at == pytest.approx(
        (0.0, 4.0, 0.0)
    )


def test_the_top_view_looks_down_on_the_centre_line_ahead_of_the_robot():
    camera = top_camera(Pose(3.0, 0.9, 0.4), TrackConfig())
    assert camera.position == (5.0, 1.0, 7.0) and camera.look_at == (5.0, 1.5, 0.0)


def test_belief_bars_stand_beside_the_track_and_grow_with_the_probability():
    bars = belief_bars(np.array([0.2, 0.5, 0.3]), ego=Pose(10.0, 1.5, 0.0), track=TrackConfig())
    y = 2.35 + 0.3 + 0.25
    heights = [0.01 + p * 1.0 for p in (0.2, 0.5, 0.3)]
    centres = [(10.0 - 0.375, y, heights[0] / 2), (10.0, y, heights[1] / 2), (10.375, y, heights[2] / 2)]
    assert np.allclose([b[0] for b in bars], centres)
    assert np.allclose([b[1] for b in bars], [(0.25, 0.25, h) for h in heights])
    clipped = belief_bars(np.array([-1.0, 2.0, 0.0]), ego=Pose(0, 0, 0), track=TrackConfig())
    assert [b[1][2] for b in clipped] == pytest.approx([0.01, 1.01, 0.01])


def test_lines_and_colours():
    lines = track_lines(TrackConfig(), -5.0, 60.0)
    assert lines.shape == (3, 2, 3)
    assert lines[:, 0, 1].tolist() == pytest.approx(
        [0.5, 2.5, 1.5]
    )  # bounds at the robots' outer edge, centre
    segments = polyline_segments([[0, 0], [1, 0], [2, 1]], z=0.02)
    assert segments.tolist() == [[[0, 0, 0.02], [1, 0, 0.02]], [[1, 0, 0.02], [2, 1, 0.02]]]
    assert polyline_segments([[0, 0]]).shape == (0, 2, 3)
    colours = segment_colors(segments, (220, 30, 30))
    assert (
        colours.dtype == np.uint8
        and colours.shape == (2, 2, 3)
        and set(map(tuple, colours.reshape(-1, 3))) == {(220, 30, 30)}
    )


@pytest.mark.parametrize(
    ("phase", "shows"),
    [("ready", False), ("countdown", False), ("running", True), ("finished", True), ("done", False)],
)
def test_trajectories_show_only_while_they_belong_to_the_race_on_screen(phase, shows):
    empty = np.zeros((0, 2))
    snapshot = RaceSnapshot(
        phase, Pose(0, 1.5, 0), Pose(-1, 1, 0), empty, empty, empty, np.zeros((0, 0, 2)), np.ones(3) / 3
    )
    assert snapshot.shows_plans is shows
